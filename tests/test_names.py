"""A method has one display name and one colour in Rerun, the evaluation figures and the report."""

import matplotlib.colors as mcolors

from study import names
from study.analysis import report
from study.evaluation import run as evaluate
from study.recording import writer as recording
from study.session import protocol


def test_every_writer_uses_the_one_colour_and_name_of_each_method():
    assert protocol.METHODS == report.METHODS == evaluate.METHODS == names.METHODS
    for i, m in enumerate(names.METHODS):
        rgb = recording.method_colour(m, i)
        assert tuple(round(255 * c) for c in mcolors.to_rgb(evaluate.COLOURS[m])) == rgb
        assert evaluate.LABELS[m] == report.DISPLAY[m] == names.DISPLAY[m]
    assert len({recording.method_colour(m) for m in names.METHODS}) == len(names.METHODS)  # told apart
    # a series that is not a method (a policy condition) takes a palette colour, not a method's
    assert names.hex_colour("ig_bayes", 0) not in {names.hex_colour(m) for m in names.METHODS}
