"""A method has one display name and one colour in Rerun, the evaluation figures and the report."""

import matplotlib.colors as mcolors

from study import names
from study.analysis import report
from study.evaluation import figures
from study.evaluation import run as evaluate
from study.recording import writer as recording
from study.session import protocol


def test_every_writer_uses_the_one_colour_and_name_of_each_method():
    assert protocol.METHODS == report.METHODS == evaluate.METHODS == names.METHODS
    for i, m in enumerate(names.METHODS):
        rgb = recording.method_colour(m, i)
        assert tuple(round(255 * c) for c in mcolors.to_rgb(figures.COLOURS[m])) == rgb
        assert figures.LABELS[m] == report.display(m) == names.DISPLAY[m]
    assert len({recording.method_colour(m) for m in names.METHODS}) == len(names.METHODS)  # told apart
    # a series that is not a method (a policy condition) takes a palette colour, not a method's
    assert names.hex_colour("ig_bayes", 0) not in {names.hex_colour(m) for m in names.METHODS}


def test_a_task_names_itself_and_the_registry_lists_the_study_tasks():
    from study.tasks import REGISTRY, study_task_names, task_class

    assert study_task_names() == ("fetch_tool", "table_assembly")  # False-Belief has no session policy
    shown = {t: names.display(t) for t in REGISTRY}
    assert shown == {t: task_class(t).display_name for t in REGISTRY}
    assert len(set(shown.values())) == len(REGISTRY) and all(v != t for t, v in shown.items())
    assert len({task_class(t).colour for t in REGISTRY}) == len(REGISTRY)
