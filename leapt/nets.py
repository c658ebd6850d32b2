"""Building blocks: conv image encoder/decoder, MLPs, and the fusion of a task's modalities.

Networks are built from :class:`leapt.spec.ModalitySpec` lists, so a task only has to describe its
data. Images arrive as uint8 ``[..., H, W, 3]`` and are scaled to [-0.5, 0.5]; convs run
channels_last (faster with bf16 autocast on this CPU).
"""

from __future__ import annotations

import math
import os

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from leapt.spec import ModalitySpec


def native_bf16() -> bool:
    """Whether this CPU computes bf16 natively (AMX tiles or AVX512-BF16). Where it does, bf16
    autocast made training steps 1.5x faster; where it does not, autocast is emulated and a
    Table-Assembly training step ran 3.4x slower than fp32 (2.7 vs 0.8 s, bench/train_step.py).
    ``LEAPT_BF16=1`` or ``0`` decides instead."""
    forced = os.environ.get("LEAPT_BF16", "").strip()
    if forced in ("0", "1"):
        return forced == "1"
    probes = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
    return any(bool(getattr(torch.cpu, name, lambda: False)()) for name in probes)


def mlp(in_dim: int, out_dim: int, hidden: int, layers: int = 2) -> nn.Sequential:
    """``layers`` hidden Linear+LayerNorm+SiLU blocks, then a Linear to ``out_dim``."""
    mods: list[nn.Module] = []
    d = in_dim
    for _ in range(layers):
        mods += [nn.Linear(d, hidden), nn.LayerNorm(hidden), nn.SiLU()]
        d = hidden
    mods.append(nn.Linear(d, out_dim))
    return nn.Sequential(*mods)


def image_to_input(img: Tensor) -> Tensor:
    """uint8 ``[N, H, W, C]`` (or float in [0, 255]) to float ``[N, C, H, W]`` in [-0.5, 0.5]."""
    # in place on the one float copy (same operations, same bits; a live step converts ~100 images)
    x = img.to(torch.float32, copy=True).div_(255.0).sub_(0.5)
    return x.permute(0, 3, 1, 2).contiguous(memory_format=torch.channels_last)


def output_to_image(x: Tensor) -> Tensor:
    """Decoder output ``[N, C, H, W]`` (centred) to uint8 ``[N, H, W, C]``."""
    y = x.to(torch.float32, copy=True).add_(0.5).clamp_(0, 1).mul_(255).round_()  # in place on one copy
    return y.to(torch.uint8).permute(0, 2, 3, 1).contiguous()


def run_stack(stack: nn.Sequential, x: Tensor) -> Tensor:
    """``stack(x)``; without autograd (inference) its SiLUs run in place (same values: the bf16
    SiLU allocations were ~10 % of a live step)."""
    if torch.is_grad_enabled():
        return stack(x)
    for m in stack:
        x = F.silu(x, inplace=True) if isinstance(m, nn.SiLU) else m(x)
    return x


class ConvEncoder(nn.Module):
    """k4-s2-p1 conv stack down to 4x4, then a Linear to ``out_dim``."""

    def __init__(self, shape: tuple[int, ...], channels: tuple[int, ...], out_dim: int):
        super().__init__()
        h, w, c = shape
        stages = int(math.log2(h // 4))
        chans = [c, *channels[:stages]]
        if len(chans) - 1 != stages or h != w or h != 4 * 2**stages:
            raise ValueError(f"image shape {shape} needs square 4*2^k pixels and >= {stages} channel stages")
        mods: list[nn.Module] = []
        for a, b in zip(chans[:-1], chans[1:], strict=True):
            mods += [nn.Conv2d(a, b, 4, 2, 1), nn.SiLU()]
        self.convs = nn.Sequential(*mods)
        self.out = nn.Linear(chans[-1] * 16, out_dim)

    def forward(self, img: Tensor) -> Tensor:
        """uint8 ``[..., H, W, C]`` -> ``[..., out_dim]``."""
        lead = img.shape[:-3]
        x = run_stack(self.convs, image_to_input(img.reshape(-1, *img.shape[-3:])))
        return self.out(x.flatten(1)).reshape(*lead, -1)


class ConvDecoder(nn.Module):
    """Linear to ``C x 4 x 4`` then k4-s2-p1 transposed convs up to the image size."""

    def __init__(self, in_dim: int, shape: tuple[int, ...], channels: tuple[int, ...]):
        super().__init__()
        h, _, c = shape
        stages = int(math.log2(h // 4))
        chans = list(reversed(channels[:stages]))  # e.g. 64, 32, 16, 8
        self.shape = shape
        self.c0 = chans[0]
        self.inp = nn.Linear(in_dim, chans[0] * 16)
        mods: list[nn.Module] = []
        outs = [*chans[1:], c]
        for i, (a, b) in enumerate(zip(chans, outs, strict=True)):
            mods.append(nn.ConvTranspose2d(a, b, 4, 2, 1))
            if i < len(outs) - 1:
                mods.append(nn.SiLU())
        self.convs = nn.Sequential(*mods)

    def forward(self, z: Tensor) -> Tensor:
        """``[..., in_dim]`` -> centred image ``[..., C, H, W]`` (float)."""
        lead = z.shape[:-1]
        x = self.inp(z.reshape(-1, z.shape[-1])).reshape(-1, self.c0, 4, 4)
        x = run_stack(self.convs, x.contiguous(memory_format=torch.channels_last))
        return x.reshape(*lead, *x.shape[1:])


def image_target(img: Tensor) -> Tensor:
    """uint8 ``[..., H, W, C]`` -> centred float ``[..., C, H, W]`` (the decoder's target)."""
    return img.float().div(255.0).sub(0.5).movedim(-1, -3)


def sum_sq(pred: Tensor, target: Tensor, dims: int) -> Tensor:
    """Squared error summed over the last ``dims`` dims (pixel losses are summed, never averaged)."""
    return (pred.float() - target.float()).pow(2).flatten(-dims).sum(-1)


class MultiEncoder(nn.Module):
    """Embeds a set of modalities (images by conv, vectors by concatenation + MLP) into one vector."""

    def __init__(self, specs: list[ModalitySpec], channels: tuple[int, ...], embed: int, hidden: int):
        super().__init__()
        self.images = [s for s in specs if s.kind == "image"]
        self.vectors = [s for s in specs if s.kind == "vector"]
        self.convs = nn.ModuleDict({s.name: ConvEncoder(s.shape, channels, embed) for s in self.images})
        vec_dim = sum(int(math.prod(s.shape)) for s in self.vectors)
        self.vec = mlp(vec_dim, embed, hidden, 1) if vec_dim else None
        parts = len(self.images) + (1 if self.vec is not None else 0)
        if parts == 0:
            raise ValueError("MultiEncoder needs at least one image or vector modality")
        self.fuse = mlp(parts * embed, embed, hidden, 1)
        self.out_dim = embed

    def forward(self, inputs: dict[str, Tensor]) -> Tensor:
        """``{name: [..., *shape]}`` -> ``[..., embed]``; a missing image counts as all zeros."""
        feats = []
        for s in self.images:
            feats.append(self.convs[s.name](inputs[s.name]))
        if self.vec is not None:
            lead = inputs[self.images[0].name].shape[:-3] if self.images else inputs[self.vectors[0].name].shape[: -len(self.vectors[0].shape)]
            vec = torch.cat([inputs[s.name].float().reshape(*lead, -1) for s in self.vectors], -1)
            feats.append(self.vec(vec))
        return self.fuse(torch.cat([f.float() for f in feats], -1))
