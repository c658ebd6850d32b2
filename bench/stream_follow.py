"""Do the belief-PT human streams believe what their own views show? Per step, for one method.

    .venv/bin/python bench/stream_follow.py [--task table_assembly] [--method leapt_gru] [--episodes 8]
        [--models models/pilot] [--world-models DIR] [--seed 1]

Runs the evaluation's test episodes (`study.evaluation.plans.episode_plan`, default ``--seed 1``:
the validation plans, neither training nor test episodes) and prints, per step, the share of
human streams whose belief sample (world classifier on ``predict_human_belief``) has the class
their d_chi view shows (ego classifier on ``predict_human_view``), and the share with the true
class. Two rows per LEAPT method: the model as it is, with the task's stream rules (so in
Table-Assembly its t = 1 is the restart's first-step path), and the same streams with the h prior's
first-step path at every step (s_{t-1} = 0 and the first-step flag; the robot's own belief is
unchanged). If the second row follows the views where the first does not, the miss is in
p(h_t | ...) after the first step, not in d_chi or in the streams' history.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from study.evaluation.episode import _sample  # noqa: E402
from study.evaluation.plans import episode_plan, run_world  # noqa: E402
from study.evaluation.run import EvalConfig, live_methods, stored_classifiers  # noqa: E402
from study.tasks import make_task  # noqa: E402


def use_first_step_path(lb) -> None:
    """From now on, run the h prior of `lb`'s human streams (not its robot) on its first-step path."""
    prior, observe_human = lb.model.h_prior, lb._observe_human
    streams = {"on": False}

    def h_prior(s, s_prev, h_prev, act, msg, msg_or, first, feat):
        if streams["on"]:
            s_prev, first = torch.zeros_like(s_prev), torch.ones_like(first)
        return prior(s, s_prev, h_prev, act, msg, msg_or, first, feat)

    def observe_streams(*a, **k):
        streams["on"] = True
        try:
            return observe_human(*a, **k)
        finally:
            streams["on"] = False

    lb.model.h_prior, lb._observe_human = h_prior, observe_streams


def follow(task, lb, clf, args) -> tuple[np.ndarray, np.ndarray]:
    """Per step: share of streams whose belief class is their view's class, and the true class."""
    views, truths = [], []
    for e in range(args.episodes):
        lb.reset(seed=e)
        v_row, t_row = [], []
        for rec in run_world(task, episode_plan(args.task, e, args.seed)):
            _, views_img, _, human = _sample(task, lb, rec, clf, args.n, "task")  # as `evaluate` feeds it
            v_row.append(np.mean(human == clf["ego"].predict(views_img)))
            t_row.append(np.mean(human == rec.step.truth.label))
        views.append(v_row)
        truths.append(t_row)
    return np.mean(views, 0), np.mean(truths, 0)


def main() -> None:
    """Print both rows (as trained; first-step path) for the method."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="table_assembly", choices=["fetch_tool", "table_assembly", "false_belief"])
    ap.add_argument("--method", default="leapt_gru", choices=["leapt_gru", "leapt_transformer"])
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--n", type=int, default=100, help="particles (default 100, as `evaluate`)")
    ap.add_argument("--seed", type=int, default=1, help="episode plans (default 1: validation, not the test's 0)")
    ap.add_argument("--models", default="models/pilot")
    ap.add_argument("--world-models", default=None, help="the method's world model from another folder")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"{args.task} {args.method}, {args.episodes} episodes (plans of seed {args.seed}), N = {args.n}: "
          "share of human streams whose belief class is ... per step")
    cfg = EvalConfig(tasks=(args.task,), methods=(args.method,), particles=args.n, seed=args.seed,
                     checkpoints=Path(args.models), world_models=Path(args.world_models) if args.world_models else None)
    task = make_task(args.task)
    lb = live_methods(cfg)(args.task, task)[args.method]
    clf = stored_classifiers(cfg)(args.task)
    for label, first in (("as trained", False), ("first-step path", True)):
        if first:
            use_first_step_path(lb)
        view, truth = follow(task, lb, clf, args)
        print(f"{label:16s} their view's : " + " ".join(f"{x:5.2f}" for x in view) + f"   mean {view.mean():.2f}")
        print(f"{label:16s} the true     : " + " ".join(f"{x:5.2f}" for x in truth) + f"   mean {truth.mean():.2f}")
    task.close()


if __name__ == "__main__":
    main()
