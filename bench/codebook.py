"""Does LEAPT use h? Codebook and sample diagnostics of trained LEAPT checkpoints.

    .venv/bin/python bench/codebook.py --task table_assembly [--ckpt checkpoints/<task>] [--methods leapt_gru]

(1) q(h | y) over every frame of the dataset: per-sample entropy (of log 16 = 2.77 nats), batch
marginal entropy, mean max probability; which codes each label class uses (mode of q) and the
purity of each code (share of its frames from its majority class); a class "owns" a code when it
is that code's majority with purity >= 0.9 (SPEC §4).
(2) Live samples (h from the prior) of the held-out episodes, classified with the task's world
classifier: per step, the share of samples on classes the robot's ground-truth belief allows and
the number of distinct classes among them (n samples per step).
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
from leapt.train import load_checkpoint  # noqa: E402


def label_key(ds) -> str:
    return next(k for k in ds.arrays if k.startswith("label_"))


@torch.no_grad()
def codebook(model, ds, classes: list[str]) -> None:
    probs = []
    for i in range(0, ds.episodes, 32):
        batch = to_batch(ds, np.arange(i, min(i + 32, ds.episodes)))
        q = model._cat(model.post_h(model.y_encoder(batch)))
        probs.append(q.probs.flatten(0, 1).reshape(-1, model.h_dim).float())
    p = torch.cat(probs)
    ent = -(p * p.clamp_min(1e-9).log()).sum(-1).mean()
    m = p.mean(0)
    ment = -(m * m.clamp_min(1e-9).log()).sum()
    code = p.argmax(-1).numpy()
    lab = ds.arrays[label_key(ds)].reshape(-1)
    print(f"  q(h|y): per-sample entropy {ent:.2f}, marginal {ment:.2f} (max {np.log(model.h_dim):.2f}), "
          f"mean max prob {p.max(-1).values.mean():.2f}, codes used {len(set(code))}")
    owned = {}
    for c in sorted(set(code)):
        counts = np.bincount(lab[code == c], minlength=len(classes))
        maj = int(counts.argmax())
        pur = counts[maj] / counts.sum()
        if pur >= 0.9:
            owned.setdefault(maj, []).append(int(c))
        print(f"    code {c:2d}: {counts.sum():5d} frames, majority {classes[maj]} purity {pur:.2f}  {counts.tolist()}")
    for k, name in enumerate(classes):
        print(f"    class {name:14s}: frames {int((lab == k).sum()):5d}, owns codes {owned.get(k, [])}")
    # weighted purity: share of all frames that sit on their code's majority class
    wp = sum(np.bincount(lab[code == c]).max() for c in set(code)) / len(code)
    print(f"  weighted code purity {wp:.2f}")


@torch.no_grad()
def samples(model, pt, ds, episodes, clf, n: int) -> None:
    T = ds.T
    share = np.zeros(T)
    kinds = np.zeros(T)
    kl = np.zeros(T)
    for e in episodes:
        live = LiveBelief(model, pt, n=n, seed=int(e), track_human=False)
        for t in range(T):
            live.observe({k: v[e, t].copy() for k, v in ds.arrays.items()})
            pred = clf.predict(live.sample_world(n)["world_image"].numpy())
            ok = ds.arrays["robot_belief"][e, t] > 0
            share[t] += ok[pred].mean()
            kinds[t] += len(set(pred.tolist()))
            h = np.bincount(pred, minlength=len(ok)) / n + 1e-3
            h /= h.sum()
            b = ds.arrays["robot_belief"][e, t].astype(float) + 1e-3
            b /= b.sum()
            kl[t] += float((h * np.log(h / b)).sum())
    share /= len(episodes)
    kinds /= len(episodes)
    kl /= len(episodes)
    print("  prior samples, share consistent with the robot's belief per t: " + " ".join(f"{x:.2f}" for x in share))
    print("  distinct classes among samples per t:                         " + " ".join(f"{x:.1f}" for x in kinds))
    print("  KL(samples || robot belief) per t (eps 1e-3):                  " + " ".join(f"{x:.2f}" for x in kl))
    truth_k = np.array([[int((ds.arrays["robot_belief"][e, t] > 0).sum()) for t in range(T)] for e in episodes]).mean(0)
    print("  ground-truth number of consistent classes per t:              " + " ".join(f"{x:.1f}" for x in truth_k))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="fetch_tool")
    ap.add_argument("--ckpt", default=None)
    ap.add_argument("--data", default=None)
    ap.add_argument("--methods", nargs="*", default=["leapt_gru", "leapt_transformer"])
    ap.add_argument("--n", type=int, default=32)
    args = ap.parse_args()
    torch.set_num_threads(1)
    from study.evaluation.classifiers import Classifier, checkpoint_path

    ds = load_dataset(args.data or f"data/{args.task}")
    classes = list(ds.manifest["label_classes"])
    clf = Classifier.load(checkpoint_path(args.task, "world"))
    ckpt = Path(args.ckpt or f"checkpoints/{args.task}")
    pt, _ = load_checkpoint(ckpt / "perspective.pt", task=args.task, method="perspective")
    for m in args.methods:
        model, ck = load_checkpoint(ckpt / f"{m}.pt", task=args.task, method=m)
        model.eval()
        print(f"{args.task} / {m}")
        if hasattr(model, "post_h"):
            codebook(model, ds, classes)
        samples(model, pt, ds, ck["val_episodes"], clf, args.n)


if __name__ == "__main__":
    main()
