"""`leapt-study tasks`: list the tasks and preview their worlds."""

from __future__ import annotations

import argparse

from study.commands import text_table
from study.registry import TASKS_OR_ALL, task_names


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tasks", help="list the tasks or preview one as a contact sheet",
                       description="List the simulated tasks, or render one scripted episode of a task "
                       "to a contact sheet PNG (robot, human and world frames with the ground truth).")
    tsub = p.add_subparsers(dest="tasks_command", metavar="ACTION")
    lp = tsub.add_parser("list", help="list the tasks with their cameras, vocabularies and actions")
    lp.set_defaults(func=run_list)
    pp = tsub.add_parser("preview", help="write a contact sheet of one episode")
    pp.add_argument("--task", required=True, choices=TASKS_OR_ALL, help="which task, or all")
    pp.add_argument("--out", default=None,
                    help="PNG to write (default docs/img/preview_<task>.png); with --task all, a folder")
    pp.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    pp.add_argument("--force", action="store_true",
                    help="overwrite an existing --out file (the default docs/img previews are always rewritten)")
    pp.set_defaults(func=run_preview)
    p.set_defaults(func=run_list)


def run_list(args: argparse.Namespace) -> int:
    """The tasks as one aligned table, then each task's full vocabulary and actions."""
    import textwrap

    from study.tasks import CAMERAS, task_class

    listed = task_names()
    classes = [task_class(name) for name in listed]
    print(text_table(
        ("task", "name", "T", "study task", "hidden label", "classes", "queries", "answers", "robot actions"),
        [(n, c.display_name, c.T, "yes" if c.study_task else "no", c.label_name, len(c.label_classes),
          len(c.vocab.queries), len(c.vocab.answers), len(c.robot_actions)) for n, c in zip(listed, classes, strict=True)],
        right=(2, 5, 6, 7, 8)))
    print(f"\nEvery task renders the cameras {', '.join(CAMERAS)}.")
    for name, cls in zip(listed, classes, strict=True):
        print(f"\n{name}")
        for what, values in (("classes", cls.label_classes), ("queries", cls.vocab.queries),
                             ("answers", cls.vocab.answers), ("robot actions", cls.robot_actions)):
            print(textwrap.fill(", ".join(map(str, values)), width=100, initial_indent=f"  {what:<15}",
                                subsequent_indent=" " * 17, break_on_hyphens=False))
    return 0


def run_preview(args: argparse.Namespace) -> int:
    from pathlib import Path

    from study.outputs import check_output_dir, check_output_file
    from study.preview import write_preview

    def target(task: str, path: Path) -> Path:  # the project's own previews are rewritten; others need --force
        ours = path.resolve() == Path(f"docs/img/preview_{task}.png").resolve()
        return check_output_file(path, "--out", force=args.force, ours=ours, create_parent=True)

    if args.task == "all":
        folder = check_output_dir(Path(args.out or "docs/img"), "--out")
        paths = {task: target(task, folder / f"preview_{task}.png") for task in task_names()}
        for task in paths:
            print(f"wrote {write_preview(task, paths[task], args.seed)}")
        return 0
    path = target(args.task, Path(args.out or f"docs/img/preview_{args.task}.png"))
    out = write_preview(args.task, path, args.seed)
    print(f"wrote {out}")
    return 0
