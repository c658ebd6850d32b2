"""Every query and answer symbol round-trips through its one-hot encoding; key maps are usable."""

import numpy as np
import pytest

from study.tasks import TASK_NAMES, task_class


@pytest.mark.parametrize("name", TASK_NAMES)
def test_symbols_round_trip(name):
    vocab = task_class(name).vocab
    for a in vocab.answers:
        vec = vocab.encode_answer(a)
        assert vec.sum() == 1.0 and vec.dtype == np.float32
        assert vocab.decode_answer(vec) == a
    for q in vocab.queries:
        assert vocab.decode_query(vocab.encode_query(q)) == q
    with pytest.raises(ValueError, match="unknown answer"):
        vocab.encode_answer("no-such-answer")


@pytest.mark.parametrize("name", TASK_NAMES)
def test_options_have_distinct_keys_and_coarser_answers_exist(name):
    vocab = task_class(name).vocab
    for q in vocab.queries:
        opts = vocab.answer_options(q)
        assert len({o.key for o in opts}) == len(opts)
        for o in opts:
            assert len(o.key) == 1
            for c in o.coarser:
                assert c in vocab.answers
