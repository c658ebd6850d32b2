"""Every method and every registered task has one display name and one colour, told apart from the
others', and Rerun, the evaluation figures and the report use them."""

import matplotlib.colors as mcolors
import pytest

from leapt import models
from study import names
from study.analysis import report
from study.evaluation import figures
from study.recording import writer as recording
from study.session.protocol import load as protocol
from study.tasks import REGISTRY, make_policy, study_task_names, task_class
from study.tasks.base import Task

#: every method something can build, run or plot (a method added to any of them needs a name here)
METHODS = tuple(dict.fromkeys((*models.METHODS, *protocol.METHODS, *names.METHODS)))


def test_every_method_has_a_distinct_display_name_and_colour():
    assert METHODS, "no methods"
    missing = [m for m in METHODS if m not in names.DISPLAY or m not in names.METHOD_RGB]
    assert not missing, f"methods without a display name or colour in study/names.py: {missing}"
    shown = [names.display(m) for m in METHODS]
    assert len(set(shown)) == len(METHODS) and all(s != m for s, m in zip(shown, METHODS, strict=True))
    colours = [names.rgb(m) for m in METHODS]
    assert len(set(colours)) == len(METHODS), colours
    # a series that is not a method (a policy condition) takes a palette colour, never a method's
    assert not set(names.PALETTE_RGB) & set(colours)


def test_every_writer_uses_the_one_colour_and_name_of_each_method():
    for i, m in enumerate(METHODS):
        assert recording.method_colour(m, i) == names.rgb(m)
        assert tuple(round(255 * c) for c in mcolors.to_rgb(figures.COLOURS[m])) == names.rgb(m)
        assert figures.LABELS[m] == report.display(m) == names.DISPLAY[m]


def test_every_registered_task_has_a_display_name_and_colour_distinct_from_the_others():
    shown = {t: names.display(t) for t in REGISTRY}
    assert shown == {t: task_class(t).display_name for t in REGISTRY}
    assert len(set(shown.values())) == len(REGISTRY) and all(v != t for t, v in shown.items())
    colours = {t: names.rgb(t) for t in REGISTRY}
    assert colours == {t: task_class(t).colour for t in REGISTRY}
    assert len(set(colours.values())) == len(REGISTRY), colours
    # a task that declares no colour would be the base class's grey; a method's colour is taken
    assert Task.colour not in colours.values()
    assert not set(colours.values()) & {names.rgb(m) for m in METHODS}


@pytest.mark.parametrize("task", list(REGISTRY))
def test_the_study_tasks_are_the_registered_tasks_with_a_session_robot(task):
    if task in study_task_names():
        assert make_policy(task) is not None
    else:
        with pytest.raises(ValueError, match="not a study task"):
            make_policy(task)


def test_there_is_a_study_task():
    assert study_task_names() and set(study_task_names()) <= set(REGISTRY)
