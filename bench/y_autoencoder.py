"""y -> h -> y alone: does a straight-through categorical code learn the world view in the pilot budget?

    .venv/bin/python bench/y_autoencoder.py --view full --steps 340   # the world view as collected
    .venv/bin/python bench/y_autoencoder.py --view crop --steps 340   # its non-white field stretched to 64x64

The conv encoder / decoder, 16-class straight-through h (1 % unimix), bonuses 20 / 10 and Adam 6e-4
of LEAPT's q(h | y) path, batches of 160 frames (the pilot's 16 episodes x T 10), fp32. Prints the
summed squared error against that of the dataset's mean image, the entropy of q(h | y) (per sample
and batch-marginal) and, at the end, codes used and their purity on the task's label.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from leapt.dataset_io import load_dataset  # noqa: E402
from leapt.dists import OneHotCategorical, marginal_entropy  # noqa: E402
from leapt.nets import ConvDecoder, ConvEncoder, image_target, mlp, sum_sq  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="table_assembly")
    ap.add_argument("--view", choices=("full", "crop"), default="full")
    ap.add_argument("--steps", type=int, default=340)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    ds = load_dataset(f"data/{args.task}")
    y = ds.arrays["world_image"].reshape(-1, 64, 64, 3)
    lab = ds.arrays[next(k for k in ds.arrays if k.startswith("label_"))].reshape(-1)
    if args.view == "crop":
        field = y[0].min(-1) < 240
        rows, cols = np.where(field.any(1))[0], np.where(field.any(0))[0]
        print(f"field rows {rows[0]}..{rows[-1]}, cols {cols[0]}..{cols[-1]}")
        t = torch.as_tensor(y[:, rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]).permute(0, 3, 1, 2).float()
        y = F.interpolate(t, size=(64, 64), mode="nearest").permute(0, 2, 3, 1).to(torch.uint8).numpy()
    Y = torch.as_tensor(y)
    mean_err = ((Y.float() / 255 - Y.float().mean(0) / 255) ** 2).sum((1, 2, 3)).mean()
    ch = (16, 32, 64, 64)
    enc, post, dec = ConvEncoder((64, 64, 3), ch, 128), mlp(128, 16, 128, 1), ConvDecoder(16, (64, 64, 3), ch)
    params = [*enc.parameters(), *post.parameters(), *dec.parameters()]
    opt = torch.optim.Adam(params, 6e-4)
    rng = np.random.default_rng(0)
    t0 = time.time()

    def fwd(idx):
        img = Y[idx]
        q = OneHotCategorical.from_logits(post(enc(img)), 1, 0.01)
        return q, sum_sq(dec(q.sample()), image_target(img), 3)

    for s in range(args.steps):
        q, rec = fwd(torch.as_tensor(rng.integers(0, len(Y), 160)))
        loss = rec.mean() - 20 * marginal_entropy(q.probs) + 10 * q.entropy().mean()
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 100)
        opt.step()
        if s % 85 == 0 or s == args.steps - 1:
            print(f"{s:5d} rec {rec.mean():.1f} (mean image {mean_err:.1f}) q entropy {q.entropy().mean():.2f} "
                  f"marginal {marginal_entropy(q.probs):.2f}  {time.time() - t0:.0f} s", flush=True)
    with torch.no_grad():
        idx = torch.arange(0, len(Y), 3)
        q, _ = fwd(idx)
        code, lb = q.probs.reshape(len(idx), -1).argmax(-1).numpy(), lab[idx.numpy()]
        purity = sum(np.bincount(lb[code == c]).max() for c in set(code)) / len(code)
        print(f"codes used {len(set(code))}, weighted purity on the label {purity:.2f}")


if __name__ == "__main__":
    main()
