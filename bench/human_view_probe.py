"""Can a world model read the human's own view? Belief PT with true views vs d_chi's renders.

    .venv/bin/python bench/human_view_probe.py [--task table_assembly] [--episodes 12] [--models models/pilot]

For each test episode of the evaluation (`study.evaluation.plans.episode_plan`), two beliefs per method:
(1) a LiveBelief fed the human's TRUE ego image and pose (and what the human hears, the robot's
actions), i.e. the world model running on the human's own observations; (2) the belief-PT
streams as evaluated (d_chi's renders of the robot particles' y-hat). Both are scored, per step,
by the KL of their classified samples against the human's exact belief. If (1) is far from 0 the
model cannot read the human's view even when it is perfect, and no d_chi can help; if (1) is
near 0 and (2) is not, d_chi is the bottleneck.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    """Print the per-step KL of both beliefs for every LEAPT method."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="table_assembly", choices=["fetch_tool", "table_assembly", "false_belief"])
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--particles", type=int, default=100)
    ap.add_argument("--models", default="models/pilot", help="models folder (shipped or a training folder)")
    ap.add_argument("--methods", nargs="+", default=["leapt_transformer", "leapt_gru"])
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    torch.set_num_threads(1)
    from leapt.live import LiveBelief
    from study.evaluation import metrics
    from study.evaluation.plans import episode_plan, run_world
    from study.models.store import load_classifier, load_task_models
    from study.tasks import make_task

    task = make_task(args.task)
    models = load_task_models(args.task, list(args.methods), task.modality_specs(), Path(args.models))
    clf = load_classifier(args.task, "world", Path(args.models))
    kl = {m: np.zeros((2, task.T)) for m in args.methods}
    for e in range(args.episodes):
        records = run_world(task, episode_plan(args.task, e, 0))
        for m in args.methods:
            own = LiveBelief(models.models[m], models.perspective, n=args.particles, seed=e, track_human=False)
            streams = LiveBelief(models.models[m], models.perspective, n=args.particles, seed=e)
            for t, rec in enumerate(records):
                heard = task.human_stream_inputs(rec.step)
                own.observe({**rec.arrays, "robot_image": rec.arrays["human_image"],
                             "robot_pose": rec.arrays["human_pose"], **heard})
                streams.observe(rec.arrays, human=heard)
                truth = np.asarray(rec.step.truth.human_belief, float)
                for row, images in ((0, own.sample_world()), (1, streams.predict_human_belief())):
                    labels = clf.predict(np.asarray(images["world_image"]))
                    kl[m][row, t] += metrics.kl_of_labels(labels, truth) / args.episodes
    print(f"{args.task}, {args.episodes} episodes, N = {args.particles}: KL against the human's belief per step")
    for m in args.methods:
        print(f"{m:<18} true human view : {' '.join(f'{v:5.2f}' for v in kl[m][0])}   mean {kl[m][0].mean():.2f}")
        print(f"{m:<18} d_chi streams   : {' '.join(f'{v:5.2f}' for v in kl[m][1])}   mean {kl[m][1].mean():.2f}")


if __name__ == "__main__":
    main()
