"""Contact sheets: robot / human / world frames of one scripted episode with the truth beside them."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from study.tasks import CAMERAS, Step, Task, make_task

SCALE = 3
TEXT_W = 640


def demo_episode(task: Task, seed: int) -> Iterator[Step]:
    """The task's test condition as the paper shows it, with honest answers (`Task.preview_episode`)."""
    return task.preview_episode(seed)


def _fmt(p: np.ndarray, classes: list[str]) -> str:
    return " ".join(f"{c[:10]}={v:.2f}" for c, v in zip(classes, p, strict=True) if v > 0)


def truth_lines(step: Step) -> list[str]:
    tr = step.truth
    lines = [f"t={step.t}  action={step.robot_action}  query={step.query}  answer={step.message}",
             f"true {tr.classes[tr.label]}   visible: robot={tr.visible['robot']} human={tr.visible['human']}",
             "robot belief: " + _fmt(tr.robot_belief, tr.classes),
             "human belief: " + _fmt(tr.human_belief, tr.classes)]
    for k, v in tr.state.items():
        if k != "answers":
            lines.append(f"{k}: {v}")
    return lines


def _text_panel(lines: list[str], h: int) -> np.ndarray:
    panel = np.full((h, TEXT_W, 3), 255, np.uint8)
    for i, line in enumerate(lines[: h // 17]):
        cv2.putText(panel, line[:100], (6, 16 + 17 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (20, 20, 20), 1, cv2.LINE_AA)
    return panel


def contact_sheet(task_name: str, seed: int = 0) -> np.ndarray:
    """An RGB image: one row per step, columns robot / human / world / truth."""
    task = make_task(task_name)
    rows = []
    for step in demo_episode(task, seed):
        frames = [cv2.resize(step.images[c], None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_NEAREST)
                  for c in CAMERAS]
        h = frames[0].shape[0]
        rows.append(np.concatenate(frames + [_text_panel(truth_lines(step), h)], axis=1))
    task.close()
    header = np.full((24, rows[0].shape[1], 3), 235, np.uint8)
    for i, cam in enumerate(CAMERAS):
        cv2.putText(header, f"{cam} camera", (8 + i * 64 * SCALE, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(header, f"{task_name}: truth", (8 + 3 * 64 * SCALE, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([header] + rows, axis=0)


def write_preview(task_name: str, out: str | Path, seed: int = 0) -> Path:
    """Write the contact sheet of `task_name` to a PNG."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), contact_sheet(task_name, seed)[:, :, ::-1]):
        raise OSError(f"could not write {out}")
    return out
