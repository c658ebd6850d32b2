"""What researchers see in a recording: one palette of four hues and a grey truth, class names
beside the belief bars, no entity-path legends, a key beside the KL plots, KL lines that break
between episodes, the dialogue as question -> answer with episodes counted from 1, each camera
frame stored once (encoded), and a compacted file."""

from __future__ import annotations

import colorsys
from pathlib import Path

import numpy as np
import pytest
from recording_env import METHODS, PROPS, TASKS

from study import names
from study.recording import writer
from study.recording.blueprint import default_blueprint
from study.recording.content import DialogueDocument
from study.recording.layout import BELIEFS
from study.recording.verify import read_entities
from study.recording.writer import SessionRecording, dialog_entry
from study.tasks import make_task
from study.tasks.snapshot import scene_snapshot

TASK = "fetch_tool"
EPISODES = 2


def _two_episodes(path: Path) -> tuple[int, list]:
    """Two episodes of Fetch-Tool, the robot asking at every step after the first; returns
    (steps per episode, the task's vocabulary)."""
    rng = np.random.default_rng(0)
    task = make_task(TASK)
    with SessionRecording(path, PROPS, METHODS, [TASK]) as rec:
        for episode in range(EPISODES):
            step = task.reset(seed=episode)
            for k in range(task.T):
                dialog = None
                if k > 0:
                    query = task.vocab.queries[1 + (k - 1) % (len(task.vocab.queries) - 1)]
                    step = task.step("idle", query)
                    dialog = dialog_entry(task.vocab.query_text[query], task.vocab.answer_label[step.message], 1.5)
                n = len(step.truth.classes)
                beliefs = {m: {"robot_belief": rng.dirichlet(np.ones(n)), "human_belief": rng.dirichlet(np.ones(n)),
                               "human_views": rng.integers(0, 256, (4, 64, 64, 3), dtype=np.uint8)} for m in METHODS}
                kl = {ms: {m: float(rng.gamma(1.0)) for m in METHODS} for ms in BELIEFS}
                rec.log_step(TASK, episode, step, scene_snapshot(task), beliefs, kl, dialog)
    t_steps, vocab = task.T, task.vocab
    task.close()
    return t_steps, vocab


def _rows(path: Path, entity: str) -> list[dict]:
    """Every row logged at `entity`, as {column: python value}, in step order."""
    from rerun.chunk import RrdReader

    rows = [row for chunk in RrdReader(path).stream().to_chunks() if chunk.entity_path == entity
            for row in chunk.to_record_batch().to_pylist()]
    return sorted(rows, key=lambda r: int(r.get("step") or -1))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, object]:
    path = tmp_path_factory.mktemp("display") / "P01.rrd"
    steps, vocab = _two_episodes(path)
    return path, steps, vocab


def test_four_distinct_hues_and_a_grey_truth():
    hues = {}
    for m in METHODS:
        assert writer.method_colour(m) == names.METHOD_RGB[m]
        h, s, v = colorsys.rgb_to_hsv(*(c / 255 for c in names.METHOD_RGB[m]))
        assert s > 0.4 and v > 0.5, f"{m}: {names.METHOD_RGB[m]} is too grey or dark to tell apart"
        hues[m] = 360 * h
    for a in METHODS:
        for b in METHODS:
            gap = abs(hues[a] - hues[b]) % 360
            assert a == b or min(gap, 360 - gap) >= 30, f"{a} and {b} have near hues: {hues}"
    r, g, b = names.TRUTH_RGB
    assert r == g == b and writer.TRUTH_COLOUR == names.TRUTH_RGB


def _views(container) -> list:
    if type(container).__name__ in ("Tabs", "Vertical", "Horizontal", "Grid"):
        return [v for k in container.contents for v in _views(k)]
    return [container]


def test_plots_have_no_path_legends_and_the_bars_their_class_names():
    for tab in default_blueprint(METHODS, TASKS).root_container.contents:
        views = _views(tab)
        plots = [v for v in views if type(v).__name__ in ("BarChartView", "TimeSeriesView")]
        assert len(plots) == 2 * (1 + len(METHODS)) + 2
        for v in plots:
            legend = v.properties.get("PlotLegend")
            assert legend is not None and not legend.visible.as_arrow_array().to_pylist()[0], v.name
        by_origin = {str(v.origin): v for v in views}
        p = f"/{tab.name}"
        assert type(by_origin[f"{p}/truth/classes"]).__name__ == "TextDocumentView"
        assert type(by_origin[f"{p}/metrics/key"]).__name__ == "Spatial2DView"
        assert type(by_origin[f"{p}/dialog"]).__name__ == "TextDocumentView"  # no log-level column
        assert f"{p}/world/cameras/robot/image" not in by_origin
        beliefs = next(c for c in tab.contents if getattr(c, "name", None) == "beliefs")
        assert str(_views(beliefs)[0].origin) == f"{p}/truth/classes"  # beside the bars


def test_class_names_and_the_kl_key(recorded):
    path, _, _ = recorded
    classes = _rows(path, f"/{TASK}/truth/classes")[0]["TextDocument:text"][0]
    task = make_task(TASK)
    for i, c in enumerate(task.reset(seed=0).truth.classes):
        assert f"| {i} | {c.replace('_', ' ')} |" in classes
    task.close()
    key = _rows(path, f"/{TASK}/metrics/key")[0]
    assert key["Points2D:labels"] == [names.display(m) for m in METHODS]


def test_the_dialogue_reads_question_then_answer_from_episode_1(recorded):
    path, steps, vocab = recorded
    docs = _rows(path, f"/{TASK}/dialog")
    assert [int(d["step"]) for d in docs] == list(range(EPISODES * steps))
    first, last = docs[0]["TextDocument:text"][0], docs[-1]["TextDocument:text"][0]
    assert first.startswith("**Episode 1**") and last.startswith("**Episode 2**")
    assert "INFO" not in last and "DEBUG" not in last and " t 1:" not in last  # no log level, no "ep 1 t 1:"
    lines = [ln for ln in last.splitlines() if ln.startswith("- ")]
    assert len(lines) == steps - 1
    question = vocab.query_text[vocab.queries[1]]
    assert lines[0].startswith(f"- {question} → **") and "(step 1, 1.50 s)" in lines[0]


def test_kl_lines_break_between_episodes_and_frames_are_stored_once(recorded):
    path, steps, _ = recorded
    found = read_entities(path)
    assert found[f"/{TASK}/metrics/kl"] == {steps - 1}  # a Clear at episode 1's last step, none before it
    assert not any(e.endswith("/image") for e in found)
    camera = _rows(path, f"/{TASK}/cameras/robot")
    assert len(camera) == EPISODES * steps and all(r["EncodedImage:media_type"] == ["image/png"] for r in camera)
    views = _rows(path, f"/{TASK}/methods/leapt_gru/human_view")
    assert views and all(r["EncodedImage:media_type"] == ["image/jpeg"] for r in views)


def test_the_closed_file_is_compacted(recorded):
    from rerun.chunk import RrdReader

    path, _, _ = recorded
    chunks = [c for c in RrdReader(path).stream().to_chunks() if c.entity_path.startswith(f"/{TASK}/methods/")]
    rows = sum(c.num_rows for c in chunks)
    assert rows >= 4 * len(chunks), f"{rows} rows in {len(chunks)} chunks: the file was not compacted"


def test_the_transcript_heads_a_practice_episode_as_practice():
    """The practice episode (index -1) is not shown as "Episode 0"; the study's episodes count from 1."""
    doc = DialogueDocument()
    doc.begin(-1)
    doc.exchange(0, {"query": "colour?", "answer": "red", "response_time_s": 1.5})
    assert doc.markdown().startswith("**Practice episode**") and "red" in doc.markdown()
    doc.begin(0)
    assert doc.markdown().startswith("**Episode 1**")
