"""The dialogue vocabulary of a task: queries, answers, one-hot encodings and key maps."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from participants.base import AnswerOption


@dataclass(frozen=True)
class Vocab:
    """Queries and answers of one task.

    `options` maps each query to the answers a person may give to it; `coarser` maps an answer
    to less specific answers it implies (used by participants answering coarsely).
    """

    queries: tuple[str, ...]
    answers: tuple[str, ...]
    query_text: dict[str, str]
    answer_label: dict[str, str]
    keys: dict[str, str]
    options: dict[str, tuple[str, ...]]
    coarser: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # The vocabulary is data; check it once so every later lookup can trust it.
        assert self.answers[0] == "nothing" and self.queries[0] == "none"
        for q, opts in self.options.items():
            keys = [self.keys[a] for a in opts]
            assert len(set(keys)) == len(keys), f"duplicate key in options of {q}"

    def encode_query(self, query: str) -> np.ndarray:
        return _one_hot(self.queries, query, "query")

    def encode_answer(self, answer: str) -> np.ndarray:
        return _one_hot(self.answers, answer, "answer")

    def decode_query(self, vec: np.ndarray) -> str:
        return self.queries[int(np.argmax(vec))]

    def decode_answer(self, vec: np.ndarray) -> str:
        return self.answers[int(np.argmax(vec))]

    def answer_options(self, query: str) -> tuple[AnswerOption, ...]:
        """The options shown to a participant for `query`, with keys and coarser answers."""
        return tuple(
            AnswerOption(a, self.answer_label[a], self.keys[a], self.coarser.get(a, ()))
            for a in self.options[query]
        )


def _one_hot(symbols: tuple[str, ...], symbol: str, what: str) -> np.ndarray:
    try:
        i = symbols.index(symbol)
    except ValueError:
        raise ValueError(f"unknown {what} {symbol!r}; expected one of {list(symbols)}") from None
    vec = np.zeros(len(symbols), dtype=np.float32)
    vec[i] = 1.0
    return vec
