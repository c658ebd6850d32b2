"""`leapt-study models`: export trained checkpoints into the shipped folder, and verify a folder."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from study.commands import print_help_action, table_row
from study.errors import UserError
from study.registry import task_choice, task_names

if TYPE_CHECKING:  # torch: imported where the work is done
    from study.instrument.classifiers import Classifier


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `models` sub-command (`export`, `verify`)."""
    p = sub.add_parser("models", help="export trained models to models/pilot (safetensors + sidecars); verify them",
                       description="The shipped models: `export` converts finished training checkpoints into "
                       "weights-only safetensors files with JSON sidecars; `verify` loads a folder, checks "
                       "checksums and staleness, and re-computes the held-out figures.")
    msub = p.add_subparsers(dest="models_command", metavar="ACTION")
    ep = msub.add_parser("export", help="convert checkpoints/<task>/*.pt and checkpoints/classifiers/ into --out")
    ep.add_argument("--from", dest="src", default="checkpoints", help="training folder (default checkpoints)")
    ep.add_argument("--out", default="models/pilot", help="shipped folder to write (default models/pilot)")
    ep.add_argument("--task", default="all", help=f"one of {', '.join(task_names())}, or all (default all)")
    ep.add_argument("--data", default=None,
                    help="dataset folder of the task trained on (default <from>/../data/<task>; one task only)")
    ep.add_argument("--dtype", default="bfloat16", choices=("bfloat16", "float32"),
                    help="world-model weights (default bfloat16; classifiers stay float32)")
    ep.add_argument("--only", default=None, metavar="NAMES",
                    help="comma-separated models to export (e.g. leapt_gru,baseline_s); the task's other shipped "
                    "models stay and must share the dataset and held-out split (one task only)")
    ep.set_defaults(func=export)
    vp = msub.add_parser("verify", help="load every model of a folder, check it, and re-compute its held-out figures")
    vp.add_argument("--models", default="models/pilot", help="shipped folder (default models/pilot)")
    vp.add_argument("--task", default="all", help=f"one of {', '.join(task_names())}, or all (default all)")
    vp.set_defaults(func=verify)
    p.set_defaults(func=print_help_action(p))


def export(args: argparse.Namespace) -> int:
    """Export, then print the folder's size against the 40 MB limit (exit 1 above it)."""
    import torch

    from study.trained.export import export_task

    torch.set_num_threads(1)
    tasks = task_choice(args.task)
    if args.data is not None and len(tasks) > 1:
        raise UserError("--data names one task's dataset; pass --task too")
    only = tuple(n.strip() for n in args.only.split(",") if n.strip()) if args.only is not None else None
    if only is not None and len(tasks) > 1:
        raise UserError("--only names models of one task; pass --task too")
    src, out = Path(args.src), Path(args.out)
    if not src.is_dir():
        raise UserError(f"--from {src}: no such training folder; train with `leapt-study train --preset pilot --task T` first")
    for task in tasks:
        export_task(task, src, out, Path(args.data) if args.data else None, dtype=args.dtype, only=only)
    return _print_size(out)


def _print_size(out: Path) -> int:
    from study.trained import shipped

    size = shipped.folder_bytes(out)
    limit = shipped.SIZE_LIMIT_BYTES
    print(f"{out}: {size / 2**20:.1f} MiB in all (limit {limit / 2**20:.0f} MiB)")
    if size > limit:
        print(f"{out}: over the size limit; export with --dtype bfloat16 or ship fewer models")
        return 1
    return 0


#: The columns of `models verify` (header, width; the numbers right-aligned): one line per
#: held-out figure, the model's name, dtype and size on its first.
VERIFY_COLUMNS = (("task", 14), ("model", 17), ("dtype", 8), ("MiB", 5), ("held-out figure", 15),
                  ("sidecar", 9), ("now", 9), ("check", 5))
VERIFY_RIGHT = (3, 5, 6)


def verify_row(*cells: object) -> str:
    """One line of the `models verify` table (its header too)."""
    return table_row(cells, [w for _, w in VERIFY_COLUMNS], VERIFY_RIGHT)


def verify(args: argparse.Namespace) -> int:
    """Load and check every shipped model; re-compute the held-out figures; print a table."""
    import torch

    from study.trained import shipped

    torch.set_num_threads(1)
    folder = Path(args.models)
    if not shipped.is_shipped(folder):
        raise UserError(f"{folder}: no shipped models here; run `make models` (or `leapt-study models export`)")
    problems: list[str] = []
    print(verify_row(*(h for h, _ in VERIFY_COLUMNS)))
    for task in task_choice(args.task):
        _verify_task(folder, task, problems)
    print(f"(a figure agrees when |now - sidecar| <= {shipped.RTOL:g} x max(1, |sidecar|); a classifier's "
          f"accuracy on fresh renders may fall {shipped.ACCURACY_TOLERANCE:g} below its sidecar's)")
    code = _print_size(folder)
    for p in problems:
        print(f"FAILED {p}; run `make models`")
    return 1 if problems else code


def _verify_task(folder: Path, task: str, problems: list[str]) -> None:
    """The rows of one task's models; what does not reproduce is added to `problems`."""
    from study.tasks import make_task
    from study.trained import shipped

    t = make_task(task)
    specs = t.modality_specs()
    t.close()
    sample = shipped.load_heldout(folder, task)
    for name in shipped.WORLD_NAMES:
        module, sidecar = shipped.load_world(folder, task, name, specs)
        want = sidecar["heldout"]["sample"]["metrics"]
        got = shipped.world_figures(module, sample, sidecar)
        off = shipped.figures_agree(got, want)
        if off:
            problems.append(f"{task}/{name}: held-out {off} do not reproduce")
        model = (task, name, sidecar["weights"]["dtype"], f"{sidecar['weights']['bytes'] / 2**20:.2f}")
        for i, k in enumerate(want):
            print(verify_row(*(model if i == 0 else ("",) * 4), k, f"{want[k]:.4g}",
                             f"{got.get(k, float('nan')):.4g}", "OFF" if k in off else "ok"))
    for view in shipped.CLASSIFIER_VIEWS:
        clf = shipped.load_classifier(folder, task, view)
        acc, want_acc = classifier_check(folder, task, view, clf)
        low = acc < want_acc - shipped.ACCURACY_TOLERANCE
        if low:
            problems.append(f"{task}/{shipped.classifier_name(view)}: accuracy {acc:.3f} on fresh held-out renders, "
                            f"sidecar {want_acc:.3f}")
        side = shipped.read_model(folder, task, shipped.classifier_name(view))[0]
        print(verify_row(task, shipped.classifier_name(view), side["weights"]["dtype"],
                         f"{side['weights']['bytes'] / 2**20:.2f}", "accuracy", f"{want_acc:.4f}", f"{acc:.4f}",
                         "LOW" if low else "ok"))


def classifier_check(folder: Path, task: str, view: str, clf: Classifier) -> tuple[float, float]:
    """(accuracy on the first renders of the classifier's held-out stream, the sidecar's accuracy)."""
    from study.instrument.classifiers import evaluate_accuracy, render_set
    from study.trained import shipped

    side = shipped.read_model(folder, task, shipped.classifier_name(view))[0]
    x, y = render_set(task, view, shipped.CLASSIFIER_CHECK_PER_CLASS, int(side["heldout"]["render_seed"]))
    return evaluate_accuracy(clf, x, y), float(side["heldout"]["accuracy"])
