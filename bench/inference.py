"""Latency of one live step for all four methods together, N particles (SPEC §8: <= 50 ms at N=32).

    .venv/bin/python bench/inference.py [--task fetch_tool] [--n 32] [--models models/pilot] [--all | --paired]

By default it prints the main table within about a minute: the robot's belief alone, the step with
perspective-taking in fp32, and the whole session step beside its baseline ("session, before").
``--all`` adds the long variants (the bf16 rows, which are emulated and slow on a CPU without native
bf16, and their baselines).

Measures, per step and summed over the four methods: (a) ``observe`` (the robot's belief
particles), (b) ``observe`` with belief perspective-taking (human streams: decode y-hat, d_chi,
human inference) plus ``sample_world`` and ``predict_human_view``. The shipped models (or
``--models DIR``, also a raw checkpoints/ folder) are used when present (the latency does not depend on the weights).
The steps come from data/<task> when it was collected, else ``--episodes`` episodes are simulated
(a fresh clone has no data/). One thread; the PT mode is timed in
fp32 and with bf16 autocast. The last row is the baseline measured in the same run: the bf16 step
with Baseline-D's single latent decoded, rendered and tracked N times, as before `LiveBelief`
computed one copy for a deterministic model; timings here move 2x between runs, the ratio is the
figure. The "re-cast" row is the bf16 step as it was before `LiveBelief` held copies of the
networks whose layer weights are stored in bf16 (autocast then cast every weight at every call) and
before a deterministic model's one latent ran in fp32 (the same bits for the stochastic methods).
`--paired` prints only that comparison, the two run in turn on every step (drift cancels; the
median of the per-step ratios). The "copies" row is the step with the image conversions and activations as they were before
they ran in place (the same values, more allocations).

The "session" rows are the whole step of a study session (``study.session.levels.measure_step``:
``observe`` with the human streams, the robot's and the simulated human's task-complete samples
classified by the world classifier, the human's views), with autocast as a session decides it
(``leapt.nets.native_bf16``); "session, before" is the same step with the decoders' input Linear
and first transposed conv unfolded, their last layer a plain transposed convolution, and the classifier with its BatchNorms unfolded and Baseline-D's
repeated sample classified N times, as before those changes (the same labels).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from leapt.dataset_io import load_dataset  # noqa: E402
from leapt.live import LiveBelief  # noqa: E402
from leapt.models import METHODS  # noqa: E402
from leapt.nets import native_bf16  # noqa: E402
from leapt.train import build_module  # noqa: E402
from study.errors import UserError  # noqa: E402
from study.instrument.classifiers import Classifier  # noqa: E402
from study.tasks import model_config  # noqa: E402


def dataset(task: str, episodes: int):
    """data/<task> when collected; otherwise ``episodes`` episodes freshly simulated (a fresh clone
    has no data/, and the shipped models need the task's own inputs, d_chi's scene among them)."""
    path = Path("data") / task
    if path.exists():
        return load_dataset(path), str(path)
    from study.collect import collect_arrays

    return collect_arrays(task, episodes, seed=BENCH_SEED, progress=False), f"{episodes} simulated episodes"


#: The collection seed of the episodes simulated when there is no data/<task> (not a training seed).
BENCH_SEED = 99


def _copying_conversions():
    """Patch in the conversions as they were before this round's in-place ones (the baseline of
    the "copies" row): a fresh tensor per operation, SiLU not in place. Returns an undo function."""
    import leapt.models.base as base
    import leapt.nets as nets
    import leapt.perspective as perspective

    def to_input(img):
        return img.float().div(255.0).sub(0.5).permute(0, 3, 1, 2).contiguous(memory_format=torch.channels_last)

    def to_image(x):
        return ((x.float() + 0.5).clamp(0, 1) * 255).round().to(torch.uint8).permute(0, 2, 3, 1).contiguous()

    saved = (nets.image_to_input, nets.run_stack, base.output_to_image, perspective.output_to_image)
    nets.image_to_input, nets.run_stack = to_input, lambda stack, x: stack(x)
    base.output_to_image = perspective.output_to_image = to_image

    def undo():
        nets.image_to_input, nets.run_stack, base.output_to_image, perspective.output_to_image = saved
    return undo


def _before_session_changes():
    """Patch in the session step as it was before the folded first and sub-pixel last decoder
    layers and the folded classifier (the baseline of the "session, before" row). Returns an undo function."""
    import leapt.nets as nets

    saved = (nets.subpixel_transpose, nets.linear_then_transpose, Classifier.predict)

    def predict(self, images, batch: int = 256):
        from study.instrument.classifiers import to_input

        with torch.no_grad():
            x = to_input(images)
            return np.concatenate([self.model(x[i:i + batch]).argmax(1).numpy() for i in range(0, len(x), batch)])

    def linear_then_transpose(z, linear, layer, c0, cache):
        return layer(linear(z).reshape(-1, c0, 4, 4).contiguous(memory_format=torch.channels_last))

    nets.subpixel_transpose = lambda x, layer, cache: layer(x)
    nets.linear_then_transpose = linear_then_transpose
    Classifier.predict = predict

    def undo():
        nets.subpixel_transpose, nets.linear_then_transpose, Classifier.predict = saved
    return undo


def _recasting_weights():
    """Patch in the live step as it was before the bf16 weight copies (the baseline of the
    "PT bf16, re-cast" row): autocast casts every layer weight at every call, and a deterministic
    model's one latent runs under autocast too. Returns an undo function."""
    import leapt.live as live

    saved = live.with_bf16_weights, LiveBelief.__init__

    def init(self, *args, bf16: bool = False, **kwargs):
        saved[1](self, *args, bf16=bf16, **kwargs)
        self.bf16 = bf16

    live.with_bf16_weights, LiveBelief.__init__ = (lambda module: module), init

    def undo():
        live.with_bf16_weights, LiveBelief.__init__ = saved
    return undo


def session_step(live: LiveBelief, step: dict, clf) -> None:
    """What a study session computes per method and step (study.session.levels.measure_step)."""
    live.observe(step)
    clf.predict(np.asarray(live.sample_world()["world_image"]))
    clf.predict(np.asarray(live.predict_human_belief()["world_image"]))
    live.predict_human_view(step["human_pose"], n=min(8, live.n))


def world_classifier(task: str, models: Path):
    """The task's world classifier from the models folder (None when there is none)."""
    from study.trained.store import load_classifier

    try:
        return load_classifier(task, "world", models)
    except UserError as exc:  # the session rows are skipped, the others still run
        print(f"(no world classifier in {models}: {exc}; the session rows are skipped)")
        return None


def load(task: str, method: str, models: Path, specs):
    from study.trained import shipped
    from study.trained.store import load_module

    if (models / task / f"{method}.pt").exists() or shipped.sidecar_path(models, task, method).exists():
        return load_module(task, method, None, models)[0]
    torch.manual_seed(0)
    return build_module(method, specs, model_config(task)).eval()


MODES = ("observe", "observe+PT", "observe+PT bf16", "PT bf16, re-cast", "PT bf16, D x N", "PT bf16, copies",
         "session", "session, before")
MAIN_MODES = ("observe", "observe+PT", "session", "session, before")  #: the default table (about a minute)
PATCHES = {"PT bf16, copies": _copying_conversions, "session, before": _before_session_changes,
           "PT bf16, re-cast": _recasting_weights}


def time_mode(mode: str, models: dict, pt, ds, clf, args, per: dict, total: list) -> None:
    """Run ``args.episodes`` episodes in ``mode``; append each method's and each step's seconds."""
    undo = PATCHES[mode]() if mode in PATCHES else None
    bf16 = "bf16" in mode or (mode.startswith("session") and native_bf16())
    try:
        for e in range(args.episodes):
            lives = {m: LiveBelief(models[m], pt, n=args.n, seed=e, track_human=mode != "observe", bf16=bf16) for m in METHODS}
            if mode == "PT bf16, D x N":  # the baseline: Baseline-D's one latent computed N times, as before
                lives["baseline_d"].m, lives["baseline_d"].bf16 = args.n, True  # N latents under autocast
                lives["baseline_d"].reset()
            for t in range(ds.T):
                step = {k: v[e, t] for k, v in ds.arrays.items()}
                t_all = time.perf_counter()
                for m, live in lives.items():
                    t0 = time.perf_counter()
                    if mode.startswith("session"):
                        session_step(live, step, clf)
                    else:
                        live.observe(step)
                        if mode != "observe":
                            live.sample_world()
                            live.predict_human_view(step["human_pose"])
                    if t > 0:  # the first step of an episode has no history to run over
                        per[m].append(time.perf_counter() - t0)
                if t > 0:
                    total.append(time.perf_counter() - t_all)
    finally:
        if undo is not None:
            undo()


def pt_step(lives: dict, step: dict) -> float:
    """Seconds of one PT step (observe with the human streams, sample_world, predict_human_view)
    of all four methods."""
    t0 = time.perf_counter()
    for live in lives.values():
        live.observe(step)
        live.sample_world()
        live.predict_human_view(step["human_pose"])
    return time.perf_counter() - t0


def paired_recast_ratio(models: dict, pt, ds, args) -> None:
    """The bf16 PT step with the weight copies against the same step re-casting the weights,
    the two run in turn on every step (alternating which goes first), so that the machine's drift
    hits both alike; prints the median of the per-step ratios."""
    ratios = []
    for _ in range(args.rounds):
        for e in range(args.episodes):
            copies = {m: LiveBelief(models[m], pt, n=args.n, seed=e, bf16=True) for m in METHODS}
            undo = _recasting_weights()
            try:
                recast = {m: LiveBelief(models[m], pt, n=args.n, seed=e, bf16=True) for m in METHODS}
            finally:
                undo()
            for t in range(ds.T):
                step = {k: v[e, t] for k, v in ds.arrays.items()}
                pair = (copies, recast) if (e + t) % 2 == 0 else (recast, copies)
                first, second = pt_step(pair[0], step), pt_step(pair[1], step)
                if t > 0:
                    ratios.append(first / second if pair[0] is copies else second / first)
    q1, med, q3 = np.percentile(ratios, [25, 50, 75])
    print(f"paired per-step ratio, the PT step (bf16) with the weight copies / re-casting every weight, "
          f"the same steps in turn: {med:.3f} (IQR {q1:.3f}-{q3:.3f}, {len(ratios)} steps)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="fetch_tool")
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=1,
                    help="repeat the modes this many times, interleaved (shared-machine drift hits every mode alike)")
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MAIN_MODES),
                    help=f"which rows to time (default: {', '.join(MAIN_MODES)})")
    ap.add_argument("--all", action="store_true", help="every row, the long bf16 variants included (minutes)")
    ap.add_argument("--models", "--ckpt", dest="models", default="models/pilot",
                    help="models folder: shipped (default models/pilot) or a raw checkpoints/ folder")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the CPU has 2 cores, shared)")
    ap.add_argument("--paired", action="store_true",
                    help="only the paired ratio of the bf16 weight copies against re-casting, step by step")
    args = ap.parse_args()
    if args.all:
        args.modes = list(MODES)
    torch.set_num_threads(args.threads)
    ds, src = dataset(args.task, args.episodes)
    args.episodes = min(args.episodes, ds.episodes)  # a collected data/ may hold fewer
    ckpt = Path(args.models)
    pt = load(args.task, "perspective", ckpt, ds.specs)
    models = {m: load(args.task, m, ckpt, ds.specs) for m in METHODS}
    if args.paired:
        return paired_recast_ratio(models, pt, ds, args)
    clf = world_classifier(args.task, ckpt)
    modes = [m for m in args.modes if clf is not None or not m.startswith("session")]
    results = {mode: ({m: [] for m in METHODS}, []) for mode in modes}
    for _ in range(args.rounds):
        for mode in modes:
            time_mode(mode, models, pt, ds, clf, args, *results[mode])
    print(f"data {src}, N={args.n} particles, {args.rounds} x {args.episodes} episodes x T{ds.T}, "
          f"{args.threads} thread(s); median ms per step (steps 1.. of each episode)")
    print(f"{'mode':16s} " + " ".join(f"{m:>18s}" for m in METHODS) + f" {'all four':>10s} {'p90 all':>8s}")
    for mode, (per, total) in results.items():
        row = " ".join(f"{1000 * np.median(per[m]):18.1f}" for m in METHODS)
        print(f"{mode:16s} {row} {1000 * np.median(total):10.1f} {1000 * np.percentile(total, 90):8.1f}")
    print_ratios({mode: np.median(total) for mode, (_, total) in results.items()})


def print_ratios(median: dict[str, float]) -> None:
    """Each row against its baseline measured in the same run (the figures this bench reports)."""
    if {"observe+PT bf16", "PT bf16, re-cast"} <= median.keys():
        print(f"ratio, the PT step / the same with every weight cast at every call and Baseline-D under "
              f"autocast (before the bf16 weight copies), same run: "
              f"{median['observe+PT bf16'] / median['PT bf16, re-cast']:.2f}")
    if {"observe+PT bf16", "PT bf16, D x N"} <= median.keys():
        print(f"ratio, the PT step (observe+PT bf16) / the same with Baseline-D computed N times, same run: "
              f"{median['observe+PT bf16'] / median['PT bf16, D x N']:.2f}")
    if {"observe+PT bf16", "PT bf16, copies"} <= median.keys():
        print(f"ratio, the PT step / the same with copying image conversions and SiLU (before the "
              f"in-place ones), same run: {median['observe+PT bf16'] / median['PT bf16, copies']:.2f}")
    if {"session", "session, before"} <= median.keys():
        print(f"ratio, the whole session step (autocast {'on' if native_bf16() else 'off'}: "
              f"{'native' if native_bf16() else 'no native'} bf16 here) / the same before the folded and "
              f"sub-pixel decoder layers and the folded classifier, same run: "
              f"{median['session'] / median['session, before']:.2f} (SPEC §8: the session step <= 50 ms "
              f"on a quiet machine with native bf16)")


if __name__ == "__main__":
    main()
