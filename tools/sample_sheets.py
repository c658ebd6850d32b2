"""Sample sheets of trained models, to look at by eye: docs/img/samples_<task>_<method>.png.

    .venv/bin/python tools/sample_sheets.py --task fetch_tool [--ckpt checkpoints/fetch_tool] [--n 12]

Each sheet: (1) posterior reconstructions of held-out episodes (true world image y_t over the
reconstruction from the posterior, t = 1..T); (2) task-complete samples from the live belief (h from
the prior) of one held-out episode. For Fetch-Tool the dialogue of (2) is set to the paper's
evaluation: no answer at t=1, then "colour", then "type" of the episode's tool, so the rows show
the samples after 0, 1 and 2 answers; (3) the human view predicted by d_chi next to the true one.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from leapt.data import to_batch  # noqa: E402
from leapt.dataset_io import load_dataset  # noqa: E402
from leapt.live import LiveBelief  # noqa: E402
from leapt.models import METHODS  # noqa: E402
from leapt.nets import output_to_image  # noqa: E402
from leapt.train import load_checkpoint  # noqa: E402


def fetch_tool_dialogue(ds, episode: int) -> list[tuple[str, str]]:
    """(query, answer) per step for the evaluation dialogue: none, colour, type, then silence."""
    label = ds.manifest["label_classes"][int(ds.arrays["label_tool"][episode, 0])]
    colour, kind = label.split("_", 1)
    plan = [("none", "nothing"), ("colour", f"colour:{colour}"), ("type", f"type:{kind}")]
    return plan + [("none", "nothing")] * (ds.T - len(plan))


def episode_steps(ds, episode: int, dialogue: list[tuple[str, str]] | None) -> list[dict]:
    steps = [{k: v[episode, t].copy() for k, v in ds.arrays.items()} for t in range(ds.T)]
    if dialogue:
        queries, answers = ds.manifest["queries"], ds.manifest["answers"]
        for step, (q, a) in zip(steps, dialogue, strict=False):
            step["query"] = np.eye(len(queries), dtype=np.float32)[queries.index(q)]
            step["message"] = np.eye(len(answers), dtype=np.float32)[answers.index(a)]
    return steps


def sheet(task: str, method: str, ds, model, pt, episodes: list[int], n: int, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    T = ds.T
    batch = to_batch(ds, np.array(episodes))
    with torch.no_grad():
        lat = model.posterior_world(batch)
        rec = output_to_image(model.y_dec["world_image"](model.world_latent(lat)).flatten(0, 1)).reshape(len(episodes), T, *ds.arrays["world_image"].shape[2:])
    e = episodes[0]
    dialogue = fetch_tool_dialogue(ds, e) if task == "fetch_tool" else None
    steps = episode_steps(ds, e, dialogue)
    live = LiveBelief(model, pt, n=n, seed=0)
    rows, labels = [], []
    show = 3 if task == "fetch_tool" else T
    for t, step in enumerate(steps):
        live.observe(step)
        if t < show:
            rows.append(live.sample_world()["world_image"].numpy())
            if dialogue:
                labels.append(f"t={t + 1}: {t} answer{'s' if t != 1 else ''}" + (f" (last: {dialogue[t][1]})" if t else ""))
            else:
                labels.append(f"t={t + 1} samples")
    views = live.predict_human_view(steps[-1]["human_pose"], n)["robot_image"].numpy()

    cols = max(T, n + 1)
    nrows = 2 * len(episodes) + len(rows) + 1
    fig, axes = plt.subplots(nrows, cols, figsize=(cols * 0.9, nrows * 1.0 + 0.6))
    for ax in axes.flat:
        ax.axis("off")
    r = 0
    for i, ep in enumerate(episodes):
        for t in range(T):
            axes[r, t].imshow(ds.arrays["world_image"][ep, t])
            axes[r + 1, t].imshow(rec[i, t].numpy())
        axes[r, 0].set_title(f"ep {ep}: true y_t (t=1..{T})", fontsize=7, loc="left")
        axes[r + 1, 0].set_title("posterior reconstruction", fontsize=7, loc="left")
        r += 2
    for row, lab in zip(rows, labels, strict=True):
        axes[r, 0].imshow(ds.arrays["world_image"][e, 0])
        axes[r, 0].set_title("truth", fontsize=6)
        for j in range(n):
            axes[r, j + 1].imshow(row[j])
        axes[r, 1].set_title(f"ep {e}, {lab}: samples, h from the prior", fontsize=7, loc="left")
        r += 1
    axes[r, 0].imshow(ds.arrays["human_image"][e, T - 1])
    axes[r, 0].set_title("human sees", fontsize=6)
    for j in range(n):
        axes[r, j + 1].imshow(views[j])
    axes[r, 1].set_title(f"t={T}: d_chi(y-hat, human pose) samples", fontsize=7, loc="left")
    fig.suptitle(f"{task} / {method}", fontsize=9)
    fig.tight_layout(pad=0.3)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="fetch_tool")
    ap.add_argument("--ckpt", default=None)
    ap.add_argument("--data", default=None)
    ap.add_argument("--n", type=int, default=12, help="samples per row")
    ap.add_argument("--out", default="docs/img")
    ap.add_argument("--methods", nargs="*", default=list(METHODS))
    args = ap.parse_args()
    torch.set_num_threads(1)
    ds = load_dataset(args.data or f"data/{args.task}")
    ckpt = Path(args.ckpt or f"checkpoints/{args.task}")
    pt, _ = load_checkpoint(ckpt / "perspective.pt", task=args.task, method="perspective")
    for m in args.methods:
        model, ck = load_checkpoint(ckpt / f"{m}.pt", task=args.task, method=m)
        held = ck["val_episodes"][:2] or [0]
        path = Path(args.out) / f"samples_{args.task}_{m}.png"
        sheet(args.task, m, ds, model, pt, held, args.n, path)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
