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


def test_streams_resample_where_nothing_moved_the_hidden_state():
    """Fetch-Tool: at every step; False-Belief: never; Table-Assembly: only at steps into which
    the robot moved no table (the arrays of real steps decide)."""
    ft, fb = make_task("fetch_tool"), make_task("false_belief")
    assert ft.stream_resampling() is True and fb.stream_resampling() is False
    ft.close()
    fb.close()
    ta = make_task("table_assembly")
    try:
        rule = ta.stream_resampling()
        ta.reset(seed=3, table_x=0.0)
        for action, resamples in (("idle", True), ("table_right", False), ("table_left", False), ("push_down", True)):
            step = ta.step(action, "where")
            assert rule(ta.step_arrays(step)) is resamples, action
    finally:
        ta.close()
