"""Do the robot's particles keep their identity across its own False-Belief swap?

    .venv/bin/python bench/particle_identity.py [--models models/pilot] [--episodes 24]

In a switched test episode the robot swaps the boxes at step 1, so step 2 shows every box on the
other side. A robot particle that keeps its hypothesis (which box holds the drill) must therefore
change its drill side from step 1 to step 2. The robot cannot see inside the boxes, so a particle
that instead changes box keeps its side and still looks right in the robot's belief histogram,
but its belief-PT human stream, which saw that particle's world while the human was at the
boxes, is then scored against another world. The share of particles that keep their side across
the swap is therefore the share of broken identities; per-stream False-Belief accuracy drops
from step 1 to step 2 by about as much. Beside it, the share of human streams whose own belief
changes side from step 1 to step 2, in either condition: the human is away then and sees nothing
that could change it. An exact model scores 0 on both.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TASK = "false_belief"


def identity_shares(module, perspective, classifier, task, episodes: int, particles: int) -> dict[str, list[float]]:
    """Per test episode, from step 1 to step 2: in switched episodes the share of robot particles
    whose drill side stays (after the robot's swap it must change), and in every episode the share
    of belief-PT human streams whose drill side changes (the human, away from step 2 on, sees
    nothing that could change it)."""
    from leapt.live import LiveBelief
    from study.evaluation.plans import episode_plan, run_world

    live = LiveBelief(module, perspective, n=particles)
    out: dict[str, list[float]] = {"robot_kept": [], "streams_switched": [], "streams_not_switched": []}
    for e in range(episodes):
        plan = episode_plan(TASK, e, 0)
        live.reset(seed=e)
        sides, streams = [], []
        for rec in run_world(task, plan)[:3]:
            live.observe(rec.arrays, human=task.human_stream_inputs(rec.step))
            sides.append(classifier.predict(np.asarray(live.sample_world()["world_image"])))
            streams.append(classifier.predict(np.asarray(live.predict_human_belief()["world_image"])))
        if plan.condition == "switched":
            out["robot_kept"].append(float(np.mean(sides[2] == sides[1])))
        out[f"streams_{plan.condition}"].append(float(np.mean(streams[2] != streams[1])))
    return out


def main() -> None:
    """Print the share of broken particle identities per LEAPT method."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", default="models/pilot", help="world models (shipped or a training folder)")
    ap.add_argument("--instrument", default="models/pilot", help="d_chi and the world classifier (shipped folder)")
    ap.add_argument("--episodes", type=int, default=24, help="test episodes (half of them switched)")
    ap.add_argument("--particles", type=int, default=100)
    ap.add_argument("--methods", nargs="+", default=["leapt_transformer", "leapt_gru"])
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    torch.set_num_threads(1)
    from study.models.store import load_classifier, load_module, load_task_models
    from study.tasks import make_task

    task = make_task(TASK)
    try:
        specs = task.modality_specs()
        perspective = load_task_models(TASK, [], specs, Path(args.instrument)).perspective
        classifier = load_classifier(TASK, "world", Path(args.instrument))
        for method in args.methods:
            module, _ = load_module(TASK, method, specs, Path(args.models))
            shares = identity_shares(module, perspective, classifier, task, args.episodes, args.particles)
            kept = shares["robot_kept"]
            print(f"{method:18s} {args.models}: particles keeping their side across the swap "
                  f"{np.mean(kept):.3f} (per switched episode {np.round(kept, 2).tolist()}; exact: 0)")
            print(f"{'':18s} human streams changing side at step 2 (the human away): switched "
                  f"{np.mean(shares['streams_switched']):.3f}, not switched {np.mean(shares['streams_not_switched']):.3f} (exact: 0)")
    finally:
        task.close()


if __name__ == "__main__":
    main()
