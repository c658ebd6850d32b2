"""What belief-PT human streams are fed: each task's rule (docs/MODELS.md), overridable."""

import numpy as np

from study.tasks import make_task


def _step(name: str, query: str):
    task = make_task(name)
    task.reset(seed=3)
    return task, task.step("idle", query)


def test_fetch_tool_streams_hear_the_dialogue_table_assembly_streams_do_not():
    ft, step = _step("fetch_tool", "colour")
    assert ft.human_stream_inputs(step) == {}  # the robot's message and query, as heard
    ta, step = _step("table_assembly", "where")
    assert step.message not in ("nothing",)  # the human answered where the hole is
    silent = ta.human_stream_inputs(step)
    assert np.array_equal(silent["message"], ta.vocab.encode_answer("nothing"))
    assert np.array_equal(silent["query"], ta.vocab.encode_query("none"))
    assert ta.human_stream_inputs(step, dialogue=True) == {}  # an explicit choice overrides the task's
    ft.close()
    ta.close()
