"""Evaluation classifiers c(.): the measuring instrument of SPEC §5.

One small CNN per task and view, trained on freshly rendered, class-balanced images:

- "world": the task-complete image (what the robot-belief measure decodes);
- "ego": the human's ego image in states where the human can see the hidden thing (the near
  seat in Fetch-Tool, a low position in Table-Assembly, the front of the boxes in False-Belief),
  which is what visual and belief perspective-taking decode.

The labels are the task's own (`Truth.label`): the tool on the screen, the bin of d = hole_x −
table_x, the drill side. States and agent poses are varied widely so that the classifier reads
the label, not a pose it happened to see. Checkpoints live in `checkpoints/classifiers/` with a
checksum, the class names and the held-out accuracy.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from leapt.nets import version_key
from leapt.train import content_checksum, load_error
from study.outputs import atomic_write
from study.tasks import Task, make_task, seed_key, task_class, task_names

VIEWS = ("world", "ego")
FORMAT_VERSION = 2  # 2: the weights' checksum is leapt.train.content_checksum, as for every model
DEFAULT_ROOT = Path("checkpoints/classifiers")
TARGET_ACCURACY = 0.99  # SPEC §5: the instrument must be at least this accurate on held-out renders


# ---- rendering labelled examples (each task draws its own: `Task.labelled_view`) ---------
def check_task_view(task_name: str, view: str) -> None:
    """ValueError naming the valid choices for an unknown task or view."""
    if task_name not in task_names():
        raise ValueError(f"unknown task {task_name!r}; expected one of {list(task_names())}")
    if view not in VIEWS:
        raise ValueError(f"unknown view {view!r}; expected one of {list(VIEWS)}")


def render_example(task: Task, view: str, k: int, rng: np.random.Generator, max_tries: int = 50) -> np.ndarray:
    """One 64x64 RGB image of class `k` of `task` in `view` (a fresh random state and poses)."""
    check_task_view(task.name, view)
    for _ in range(max_tries):
        img = task.labelled_view(view, k, rng)
        if img is not None:
            return img
    raise RuntimeError(f"{task.name}/{view}: no state of class {k} with the hidden thing visible in {max_tries} tries")


def render_set(task_name: str, view: str, n_per_class: int, seed: int,
               task: Task | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A class-balanced render set: images (N, 64, 64, 3) uint8 and labels (N,) int64."""
    check_task_view(task_name, view)
    rng = np.random.default_rng(np.random.SeedSequence([seed, seed_key(task_name), VIEWS.index(view)]))
    own = task is None
    task = task or make_task(task_name)
    images, labels = [], []
    try:
        for _ in range(n_per_class):
            for k in range(len(task.label_classes)):
                images.append(render_example(task, view, k, rng))
                labels.append(k)
    finally:
        if own:
            task.close()
    return np.stack(images), np.asarray(labels, dtype=np.int64)


# ---- the network ----------------------------------------------------------------------------
class SmallCNN(nn.Module):
    """Four stride-2 convolutions (64² → 4²), global average pooling, a linear head."""

    def __init__(self, n_classes: int, width: int = 16) -> None:
        super().__init__()
        w = width
        layers: list[nn.Module] = []
        for c_in, c_out in ((3, w), (w, 2 * w), (2 * w, 4 * w), (4 * w, 4 * w)):
            layers += [nn.Conv2d(c_in, c_out, 3, stride=2, padding=1), nn.BatchNorm2d(c_out), nn.ReLU()]
        self.features = nn.Sequential(*layers)
        # Keep the 4x4 layout (not only the mean): positions matter for Table-Assembly's d.
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(4 * w * 16, 64), nn.ReLU(), nn.Linear(64, n_classes))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x))


def folded_features(model: SmallCNN) -> nn.Sequential:
    """``model.features`` for inference: each BatchNorm folded into its convolution (eval-mode
    statistics; the same logits to float rounding) and the ReLUs in place."""
    layers, out = list(model.features), []
    for i, layer in enumerate(layers):
        if isinstance(layer, nn.BatchNorm2d):
            continue
        if isinstance(layer, nn.Conv2d) and i + 1 < len(layers) and isinstance(layers[i + 1], nn.BatchNorm2d):
            layer = fuse_conv_bn_eval(layer.eval(), layers[i + 1].eval())
        out.append(nn.ReLU(inplace=True) if isinstance(layer, nn.ReLU) else layer)
    return nn.Sequential(*out).eval()


def as_tensor(images: np.ndarray | torch.Tensor) -> torch.Tensor:
    """Images as a tensor (an array's strides kept, a stride-0 batch included)."""
    return images if isinstance(images, torch.Tensor) else torch.as_tensor(np.asarray(images))


def to_input(images: np.ndarray | torch.Tensor) -> torch.Tensor:
    """uint8 (N, H, W, 3) or float in [0, 1] → float (N, 3, H, W) centred on 0."""
    x = as_tensor(images)
    if x.dtype == torch.uint8:
        x = x.float() / 255.0
    if x.ndim == 3:
        x = x[None]
    if x.shape[-1] == 3:
        x = x.permute(0, 3, 1, 2)
    return x.float() - 0.5


@dataclass
class Classifier:
    """A trained c(.) for one task and view, with what it was trained on and how well it does."""

    task: str
    view: str
    classes: list[str]
    model: SmallCNN
    accuracy: float  # held-out accuracy on fresh renders
    n_train: int
    n_test: int
    seed: int
    _folded: tuple | None = field(default=None, init=False, repr=False, compare=False)

    @torch.no_grad()
    def predict(self, images: np.ndarray | torch.Tensor, batch: int = 256) -> np.ndarray:
        """Class indices for images (N, 64, 64, 3) uint8, or float in [0, 1] as decoders emit.

        A batch that repeats one image (stride 0, as a deterministic model's N samples are) is
        classified once."""
        self.model.eval()
        raw = as_tensor(images)
        if raw.ndim == 4 and len(raw) > 1 and raw.stride(0) == 0:
            return np.repeat(self.predict(raw[:1], batch), len(raw))
        x = to_input(raw)
        if len(x) == 0:
            return np.zeros(0, dtype=np.int64)
        features = self._inference_features()
        return np.concatenate([self.model.head(features(x[i:i + batch])).argmax(1).numpy()
                               for i in range(0, len(x), batch)])

    def _inference_features(self) -> nn.Sequential:
        """The folded feature stack, rebuilt when the model's parameters or statistics change."""
        key = version_key(self.model)
        if self._folded is None or self._folded[0] != key:
            self._folded = (key, folded_features(self.model))
        return self._folded[1]

    def save(self, path: str | Path) -> Path:
        """Write the checkpoint (weights, class names, accuracy, SHA-256 of the weights)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().cpu() for k, v in self.model.state_dict().items()}
        buf = io.BytesIO()
        torch.save({"format": FORMAT_VERSION, "task": self.task, "view": self.view, "classes": self.classes,
                    "accuracy": self.accuracy, "n_train": self.n_train, "n_test": self.n_test, "seed": self.seed,
                    "state_dict": state, "checksum": content_checksum(state)}, buf)
        atomic_write(path, buf.getvalue())  # a kill mid-save leaves the old checkpoint, never half
        return path

    @classmethod
    def load(cls, path: str | Path) -> Classifier:
        """Read a checkpoint; ValueError if it is corrupt or of another format."""

        try:
            ck = torch.load(Path(path), map_location="cpu", weights_only=True)
        except Exception as err:  # torch raises pickle, zip and runtime errors for a bad file
            raise ValueError(load_error(path, err, "retrain it")) from None
        if not isinstance(ck, dict):
            raise ValueError(f"{path}: not a classifier checkpoint (it holds {_a(type(ck).__name__)}, not a dict); "
                             "delete it and retrain")
        if ck.get("format") != FORMAT_VERSION:
            raise ValueError(f"{path}: classifier format {ck.get('format')!r}, expected {FORMAT_VERSION}; retrain it")
        for key, want in _FIELDS:
            if not isinstance(ck.get(key), want) or isinstance(ck.get(key), bool):
                got = "missing" if key not in ck else _a(type(ck[key]).__name__)
                raise ValueError(f"{path}: field `{key}` is {got}, not {_TYPE_NAMES[key]}; the file was not written "
                                 "by `leapt-study classifiers train`, delete it and retrain")
        state = ck["state_dict"]
        if not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()) or \
                not all(isinstance(c, str) for c in ck["classes"]) or not ck["classes"]:
            raise ValueError(f"{path}: field `state_dict` or `classes` holds values of the wrong type; the file was not "
                             "written by `leapt-study classifiers train`, delete it and retrain")
        if content_checksum(state) != ck["checksum"]:
            raise ValueError(f"{path}: checksum mismatch (corrupt file); delete it and retrain")
        model = SmallCNN(len(ck["classes"]))
        try:
            model.load_state_dict(state)
        except RuntimeError as err:
            raise ValueError(f"{path}: its weights do not fit the code's classifier network "
                             f"({str(err).splitlines()[0]}); retrain it") from None
        model.eval()
        return cls(ck["task"], ck["view"], list(ck["classes"]), model, float(ck["accuracy"]), int(ck["n_train"]),
                   int(ck["n_test"]), int(ck["seed"]))


_FIELDS: tuple[tuple[str, type | tuple[type, ...]], ...] = (
    ("state_dict", dict), ("checksum", str), ("classes", list), ("task", str), ("view", str),
    ("accuracy", (int, float)), ("n_train", int), ("n_test", int), ("seed", int))  #: what Classifier.load reads
_TYPE_NAMES = {"state_dict": "a dict of tensors", "checksum": "a string", "classes": "a list of class names",
               "task": "a string", "view": "a string", "accuracy": "a number", "n_train": "an int",
               "n_test": "an int", "seed": "an int"}


def _a(name: str) -> str:
    """`name` with its indefinite article (`an int`, `a list`)."""
    return f"{'an' if name[:1] in tuple('aeiou') else 'a'} {name}"


# ---- training -------------------------------------------------------------------------------
@dataclass
class TrainConfig:
    """Sizes of one classifier's training run (defaults: the checkpointed instrument)."""

    n_train_per_class: int = 300  #: training renders per class
    n_test_per_class: int = 100  #: held-out renders per class (a different seed stream)
    epochs: int = 20  #: passes over the training renders
    batch: int = 64  #: minibatch size
    lr: float = 2e-3  #: Adam learning rate
    shift: int = 2  #: random translation in pixels (augmentation), 0 to disable


def default_config(task_name: str) -> TrainConfig:
    """The training sizes of the checkpointed instrument for `task_name` (the task's
    `classifier_settings` over the defaults)."""
    return TrainConfig(**task_class(task_name).classifier_settings)


def _augment(x: torch.Tensor, shift: int, gen: torch.Generator) -> torch.Tensor:
    # Small translations: decoded samples are not pixel-aligned with the renders.
    if shift <= 0:
        return x
    dx, dy = (int(v) for v in torch.randint(-shift, shift + 1, (2,), generator=gen))
    return torch.roll(x, shifts=(dy, dx), dims=(2, 3))


def evaluate_accuracy(clf: Classifier, images: np.ndarray, labels: np.ndarray) -> float:
    """Share of `images` that `clf` labels correctly."""
    return float((clf.predict(images) == labels).mean())


def train_classifier(task_name: str, view: str, seed: int = 0, config: TrainConfig | None = None,
                     log: Callable[[str], None] | None = None) -> Classifier:
    """Render train and held-out sets, fit a SmallCNN, and report held-out accuracy in the result."""
    cfg = config or default_config(task_name)
    task = make_task(task_name)
    try:
        x_tr, y_tr = render_set(task_name, view, cfg.n_train_per_class, seed, task)
        x_te, y_te = render_set(task_name, view, cfg.n_test_per_class, seed + 10_000, task)
        classes = list(task.label_classes)
    finally:
        task.close()
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    model = SmallCNN(len(classes))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    steps = cfg.epochs * int(np.ceil(len(x_tr) / cfg.batch))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=steps)
    x_all, y_all = to_input(x_tr), torch.as_tensor(y_tr)
    for epoch in range(cfg.epochs):
        model.train()
        perm = torch.randperm(len(x_all), generator=gen)
        total = 0.0
        for i in range(0, len(perm), cfg.batch):
            idx = perm[i:i + cfg.batch]
            loss = nn.functional.cross_entropy(model(_augment(x_all[idx], cfg.shift, gen)), y_all[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(idx)
        if log:
            log(f"{task_name}/{view} epoch {epoch + 1}/{cfg.epochs} loss {total / len(x_all):.4f}")
    clf = Classifier(task_name, view, classes, model.eval(), 0.0, len(x_tr), len(x_te), seed)
    clf.accuracy = evaluate_accuracy(clf, x_te, y_te)
    return clf


def checkpoint_path(task_name: str, view: str, root: str | Path = DEFAULT_ROOT) -> Path:
    """Where the classifier of `task_name`/`view` is stored: `<root>/<task>_<view>.pt`."""
    check_task_view(task_name, view)
    return Path(root) / f"{task_name}_{view}.pt"


def load_stored_classifier(task_name: str, view: str, root: str | Path = DEFAULT_ROOT) -> Classifier:
    """The stored classifier of `task_name`/`view` under `root`, load only: a ValueError (one
    sentence naming `leapt-study classifiers train`) when it is missing, corrupt or stale."""

    path = checkpoint_path(task_name, view, root)
    hint = f"train it with `leapt-study classifiers train --task {task_name} --out {Path(root)}`"
    if not path.is_file():
        raise ValueError(f"{path}: missing; {hint}")
    try:
        clf = Classifier.load(path)
    except (RuntimeError, KeyError, OSError) as err:
        raise ValueError(f"{path}: unreadable classifier ({type(err).__name__}); {hint}") from None
    except ValueError as err:
        raise ValueError(f"{str(err).splitlines()[0]} ({hint})") from None
    if clf.task != task_name or clf.view != view or clf.classes != list(task_class(task_name).label_classes):
        raise ValueError(f"{path}: stale, made for other classes than the task's; {hint}")
    return clf


def load_or_train_classifier(task_name: str, view: str, root: str | Path = DEFAULT_ROOT, seed: int = 0,
                             config: TrainConfig | None = None,
                             log: Callable[[str], None] | None = None) -> Classifier:
    """The stored classifier if it is intact and matches the task's classes; else train and save one."""
    path = checkpoint_path(task_name, view, root)
    if path.exists():
        try:
            clf = Classifier.load(path)
        except (ValueError, RuntimeError, KeyError, OSError) as err:
            if log:
                log(f"{path}: {err}; retraining")
        else:

            if clf.task == task_name and clf.view == view and clf.classes == list(task_class(task_name).label_classes):
                return clf
            if log:
                log(f"{path}: classes differ from the task's; retraining")
    clf = train_classifier(task_name, view, seed=seed, config=config, log=log)
    clf.save(path)
    return clf
