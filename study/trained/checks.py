"""The check table that ends `leapt-study train`: can the trained models be trusted?

Per model, on the held-out episodes of its checkpoint:

- **codebook purity** (methods whose registry entry has a codebook, `leapt.methods.Method`:
  LEAPT's): q(h | y) on every held-out frame, the mode as the frame's code; a class *owns* a
  code when it is that code's majority with purity >= 0.9 (SPEC §4). The check fails when a
  class owns no code: its posterior cannot be represented by h.
- **posterior reconstruction**: y decoded from the posterior latents (`posterior_world`), read
  by the task's world classifier; the share of frames whose label is right must be >= 0.9. For
  d_chi: the robot's view rendered from the true y at the robot's pose (what d_chi is trained
  on), read by the ego classifier, on frames whose true view the ego classifier reads right (a
  proxy for "the view shows the hidden thing": the dataset does not store visibility).
- **held-out loss**: the last validation metrics of the training run.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from leapt.data import to_batch
from leapt.dataset_io import Dataset
from leapt.methods import method as method_entry
from leapt.models.base import WorldModel
from leapt.perspective import PerspectiveModel
from study.instrument.classifiers import Classifier

PURITY = 0.9  #: a code belongs to a class when this share of its frames are of that class
RECON_ACCURACY = 0.9  #: posterior reconstructions that must be classified correctly


@dataclass
class ModelCheck:
    """The checks of one trained model."""

    method: str
    held_out: dict[str, float]
    recon_accuracy: float | None = None
    recon_required: bool = True  #: False for Baseline-D: it never sees y, its "posterior" is its ego-only belief
    purity: dict[str, float] | None = None  #: per class, the best purity among codes it is the majority of
    classes_without_code: list[str] = field(default_factory=list)

    @property
    def failures(self) -> list[str]:
        out = []
        if self.recon_required and self.recon_accuracy is not None and self.recon_accuracy < RECON_ACCURACY:
            out.append(f"posterior reconstructions classified correctly {self.recon_accuracy:.2f} < {RECON_ACCURACY}")
        if self.classes_without_code:
            out.append(f"classes without a code of purity >= {PURITY}: {', '.join(self.classes_without_code)}")
        if any(not np.isfinite(v) for v in self.held_out.values()):
            out.append("held-out loss is not finite")
        return out


def _label_key(arrays: dict) -> str:
    return next(k for k in arrays if k.startswith("label_"))


def codebook_purity(codes: np.ndarray, labels: np.ndarray, classes: list[str]) -> tuple[dict[str, float], list[str]]:
    """Per class, the best purity among the codes whose majority it is (0 if none), and the
    classes that own no code of purity >= PURITY."""
    best = dict.fromkeys(classes, 0.0)
    for c in np.unique(codes):
        counts = np.bincount(labels[codes == c], minlength=len(classes))
        maj = int(counts.argmax())
        best[classes[maj]] = max(best[classes[maj]], float(counts[maj] / counts.sum()))
    return best, [k for k, p in best.items() if p < PURITY]


@torch.no_grad()
def check_world_model(method: str, model: WorldModel, ds: Dataset, episodes: np.ndarray, clf: Classifier, held_out: dict[str, float],
                      batch: int = 16) -> ModelCheck:
    """Codebook purity and posterior reconstruction accuracy of a world model."""

    classes = list(ds.manifest["label_classes"])
    key = _label_key(ds.arrays)
    model.eval()
    right, total, codes, labels = 0, 0, [], []
    for i in range(0, len(episodes), batch):
        idx = np.asarray(episodes[i : i + batch])
        b = to_batch(ds, idx)
        lab = ds.arrays[key][idx].reshape(-1)
        post = model.posterior_world(b)
        flat = {k: v.flatten(0, 1) for k, v in post.items()}
        ys = model.decode_world(flat)
        pred = clf.predict(np.asarray(ys["world_image"]))
        right += int((pred == lab).sum())
        total += len(lab)
        if method_entry(method).codebook:
            q = model._cat(model.post_h(model.y_encoder(b)))
            codes.append(q.probs.flatten(0, 1).reshape(len(lab), -1).argmax(-1).numpy())
            labels.append(lab)
    check = ModelCheck(method, held_out, recon_accuracy=right / max(total, 1),
                       recon_required=not getattr(model, "deterministic", False))
    if codes:
        check.purity, check.classes_without_code = codebook_purity(np.concatenate(codes), np.concatenate(labels), classes)
    return check


@torch.no_grad()
def check_perspective(model: PerspectiveModel, ds: Dataset, episodes: np.ndarray, clf: Classifier, held_out: dict[str, float]) -> ModelCheck:
    """d_chi: the robot's view rendered from the true y at the robot's pose, classified."""
    key = _label_key(ds.arrays)
    true_views = ds.arrays["robot_image"][episodes].reshape(-1, *ds.arrays["robot_image"].shape[2:])
    lab = ds.arrays[key][episodes].reshape(-1)
    shows = clf.predict(true_views) == lab
    ys = ds.arrays["world_image"][episodes].reshape(-1, *ds.arrays["world_image"].shape[2:])[shows]
    poses = ds.arrays["robot_pose"][episodes].reshape(len(lab), -1)[shows]
    scene = {s.name: ds.arrays[s.name][episodes].reshape(len(lab), -1)[shows] for s in model.scene_specs}
    lab = lab[shows]
    model.eval()
    right = 0
    for i in range(0, len(ys), 64):
        inputs = {"world_image": torch.as_tensor(ys[i : i + 64]), **{k: torch.as_tensor(v[i : i + 64]) for k, v in scene.items()}}
        views = model.render(inputs, torch.as_tensor(poses[i : i + 64]))
        pred = clf.predict(np.asarray(views["robot_image"]))
        right += int((pred == lab[i : i + 64]).sum())
    return ModelCheck("perspective", held_out, recon_accuracy=right / max(len(ys), 1))


def format_table(checks: list[ModelCheck]) -> str:
    """The check table as plain text, one line per model."""
    lines = [f"{'model':18s} {'held-out loss':>13s} {'recon ok':>8s} {'codes':>24s}  verdict"]
    for c in checks:
        loss = c.held_out.get("loss", float("nan"))
        rec = "-" if c.recon_accuracy is None else f"{c.recon_accuracy:.2f}" + ("" if c.recon_required else "*")
        if c.purity is None:
            codes = "-"
        else:
            owned = sum(p >= PURITY for p in c.purity.values())
            codes = f"{owned}/{len(c.purity)} classes own one (min {min(c.purity.values()):.2f})"
        lines.append(f"{c.method:18s} {loss:13.1f} {rec:>8s} {codes:>24s}  {'ok' if not c.failures else 'FAILED'}")
    if any(not c.recon_required for c in checks):
        lines.append("* not a check: the model never sees y (Baseline-D), so its reconstruction is its ego-only belief")
    return "\n".join(lines)


def write_checks(checks: list[ModelCheck], path: Path) -> Path:
    """The checks as JSON (read by the model export into the shipped sidecars)."""
    data = {c.method: {**asdict(c), "failures": c.failures} for c in checks}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True))
    tmp.replace(path)
    return path
