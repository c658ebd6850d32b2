"""Every registered method and task has one display name and one colour, told apart from the
others', and every writer shows those: Rerun (`study.recording.writer`), the evaluation figures and
the report. Each check reads the live registries, so it runs on them as shipped and with a method
and a task added the way a contributor adds one (tests/toy_method.py, tests/toy_task.py); no check
counts the methods or the tasks."""

import pytest

from leapt import methods
from study import names, tasks
from study.analysis import report
from study.evaluation import figures
from study.recording import writer as recording
from study.tasks import make_policy, study_task_names, task_class
from study.tasks.base import Task

TOY_TASK = ("toy_ball", "toy_task:ToyBall")  #: the toy task's one registry line (tests/toy_task.py)


@pytest.fixture(params=["as shipped", "with a method and a task registered"])
def registry(request, monkeypatch):
    """The method and task registries as shipped, or each with one more line."""
    if request.param != "as shipped":
        from toy_method import ENTRY, NAME

        monkeypatch.setitem(methods.REGISTRY, NAME, ENTRY)
        monkeypatch.setitem(tasks.REGISTRY, *TOY_TASK)
    return request.param


def test_every_writer_shows_the_registered_name_and_colour_of_each_method(registry):
    # a writer that kept its own table, or a copy of the registry taken at import, fails here
    for i, (m, entry) in enumerate(methods.REGISTRY.items()):
        assert names.display(m) == report.display(m) == figures.LABELS[m] == entry.display
        assert names.rgb(m) == recording.method_colour(m, i) == entry.rgb
        assert figures.COLOURS[m] == names.hex_colour(m, i) == "#{:02x}{:02x}{:02x}".format(*entry.rgb)


def test_the_methods_are_told_apart_from_each_other_and_from_every_other_series(registry):
    listed = tuple(methods.REGISTRY)
    assert listed and names.METHODS == listed
    shown = [names.display(m) for m in listed]
    assert len(set(shown)) == len(listed) and not set(shown) & set(listed), shown  # a name, not the key
    colours = [names.rgb(m) for m in listed]
    assert len(set(colours)) == len(listed), colours
    # the truth's grey and the palette of other series (policy conditions) are never a method's
    assert names.TRUTH_RGB not in colours and not set(names.PALETTE_RGB) & set(colours)
    for j in range(len(names.PALETTE_RGB) + 1):  # and a series that is not a method gets the palette
        assert names.rgb("condition", j) == names.PALETTE_RGB[j % len(names.PALETTE_RGB)]
    assert names.display("condition") == "condition"


def test_every_task_has_its_classs_name_and_colour_told_apart_from_the_others(registry):
    registered = tuple(tasks.REGISTRY)
    for t in registered:
        cls = task_class(t)
        assert names.display(t) == report.display(t) == cls.display_name != t
        assert names.rgb(t) == cls.colour and names.hex_colour(t) == names.hex_of(cls.colour)
    shown = {names.display(t) for t in registered}
    colours = {names.rgb(t) for t in registered}
    assert len(shown) == len(colours) == len(registered), (shown, colours)
    # a task that declares no colour would be the base class's grey; a method's colour is taken
    assert Task.colour not in colours
    assert not colours & {names.rgb(m) for m in methods.REGISTRY}


def test_the_study_tasks_are_the_registered_tasks_with_a_session_robot(registry):
    study = study_task_names()
    assert study and set(study) <= set(tasks.REGISTRY)
    assert (TOY_TASK[0] in study) == (registry != "as shipped")  # a registered study task is one at once
    for t in tasks.REGISTRY:
        if t in study:
            assert make_policy(t) is not None
        else:
            with pytest.raises(ValueError, match="not a study task"):
                make_policy(t)
