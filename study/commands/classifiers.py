"""`leapt-study classifiers`: train the evaluation classifiers c(.) and print their accuracy."""

from __future__ import annotations

import argparse
from pathlib import Path

from study.commands import print_help_action
from study.errors import UserError
from study.registry import task_choice, task_names


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("classifiers", help="train the evaluation classifiers (the measuring instrument)",
                       description="Render class-balanced images of each task, train one small CNN per "
                       "task and view (world, ego), save them with a checksum and print held-out accuracy.")
    csub = p.add_subparsers(dest="classifiers_command", metavar="ACTION")
    tp = csub.add_parser("train", help="train (or retrain) classifiers and print held-out accuracy")
    tp.add_argument("--task", default="all", help=f"one of {', '.join(task_names())}, or all (default all)")
    tp.add_argument("--out", default="checkpoints/classifiers",
                    help="folder for <task>_<view>.pt (default checkpoints/classifiers)")
    tp.add_argument("--seed", type=int, default=0, help="random seed of renders and training (default 0)")
    tp.add_argument("--quiet", action="store_true", help="print only the accuracy table, not the epoch losses")
    tp.set_defaults(func=run)
    p.set_defaults(func=print_help_action(p))


def run(args: argparse.Namespace) -> int:
    import torch

    from study.instrument.classifiers import (
        TARGET_ACCURACY,
        VIEWS,
        Classifier,
        checkpoint_path,
        train_classifier,
    )
    from study.outputs import check_output_dir

    tasks = task_choice(args.task)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; give a folder for the classifier checkpoints")
    check_output_dir(out, "--out")
    torch.set_num_threads(1)  # the instrument is small; leave the other cores to training jobs
    for task in tasks:  # before any training: never overwrite a file that is not a classifier of ours
        for view in VIEWS:
            path = checkpoint_path(task, view, out)
            if path.is_dir():
                raise UserError(f"--out {out}: {path} is a folder; move it away or pass another --out")
            if path.exists():
                try:
                    Classifier.load(path)
                except (ValueError, RuntimeError, KeyError, OSError) as err:
                    raise UserError(f"{path} exists and is not a classifier `leapt-study classifiers train` wrote "
                                    f"({str(err).split(': ', 1)[-1].split(';')[0]}); nothing was changed; move it "
                                    "away or pass another --out") from None
    log = None if args.quiet else print
    rows = []
    for task in tasks:
        for view in VIEWS:
            clf = train_classifier(task, view, seed=args.seed, log=log)
            path = clf.save(checkpoint_path(task, view, out))
            rows.append((task, view, clf.accuracy, clf.n_train, clf.n_test, path))
    print(f"{'task':<16}{'view':<7}{'held-out acc':>13}{'n_train':>9}{'n_test':>8}  checkpoint")
    for task, view, acc, n_tr, n_te, path in rows:
        flag = "" if acc >= TARGET_ACCURACY else f"  BELOW {TARGET_ACCURACY:.0%}"
        print(f"{task:<16}{view:<7}{acc:>13.4f}{n_tr:>9}{n_te:>8}  {path}{flag}")
    return 0 if all(r[2] >= TARGET_ACCURACY for r in rows) else 1
