"""Building blocks: conv image encoder/decoder, MLPs, and the fusion of a task's modalities.

Networks are built from :class:`leapt.spec.ModalitySpec` lists, so a task only has to describe its
data. Images arrive as uint8 ``[..., H, W, 3]`` and are scaled to [-0.5, 0.5]; convs run
channels_last (faster with bf16 autocast on this CPU).
"""

from __future__ import annotations

import copy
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


#: The layers whose weights autocast casts to bf16 at every call (its lower-precision ops).
_AUTOCAST_WEIGHT_LAYERS = (nn.Linear, nn.Conv2d, nn.ConvTranspose2d)


def with_bf16_weights(module: nn.Module) -> nn.Module:
    """An inference copy of ``module`` whose Linear and conv weights and biases are stored in bf16:
    the values bf16 autocast casts them to, so under autocast it computes the same bits without
    re-casting every weight at every call (a live step re-cast ~130 tensors per method). Only
    those layers: the attention blocks' own projections, GRUs, norms and loose parameters keep
    their dtype, and ``module`` itself is left as it is. Use it only under autocast: outside it
    a bf16 layer fed fp32 raises."""
    twin = copy.deepcopy(module)
    # a decoder's folded input Linear and first transposed conv stay fp32: their fold is computed
    # from the fp32 weights and rounded once, at the call (linear_then_transpose)
    folded = {id(m) for d in twin.modules() if isinstance(d, ConvDecoder) for m in (d.inp, d.convs[0])}
    for layer in twin.modules():
        # exact types: not MultiheadAttention's out_proj, which its fused kernel reads beside fp32 weights
        if type(layer) in _AUTOCAST_WEIGHT_LAYERS and id(layer) not in folded:
            layer.to(torch.bfloat16)
    return twin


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
        self._inference_cache: dict = {}  # rearranged weights of the inference path

    def forward(self, z: Tensor) -> Tensor:
        """``[..., in_dim]`` -> centred image ``[..., C, H, W]`` (float)."""
        lead = z.shape[:-1]
        z = z.reshape(-1, z.shape[-1])
        if torch.is_grad_enabled() or len(self.convs) < 3:
            x = self.inp(z).reshape(-1, self.c0, 4, 4).contiguous(memory_format=torch.channels_last)
            x = run_stack(self.convs, x)
        else:
            # inference, the same function in fewer operations: the input Linear and the first
            # transposed conv (nothing between them) as one Linear, the last layer (a few output
            # channels, the slowest of the stack on this CPU) as a sub-pixel convolution
            x = linear_then_transpose(z, self.inp, self.convs[0], self.c0, self._inference_cache)
            x = run_stack(self.convs[1:-1], x)
            x = subpixel_transpose(x, self.convs[-1], self._inference_cache)
        return x.reshape(*lead, *x.shape[1:])


def subpixel_weight(w: Tensor) -> Tensor:
    """A k4-s2-p1 ``ConvTranspose2d`` weight ``[Cin, Cout, 4, 4]`` as the weight ``[4*Cout, Cin, 3, 3]``
    of a stride-1, padding-1 convolution that computes the four output parities side by side,
    channel ``(2a + b) * Cout + c`` holding output pixel ``(2m + a, 2n + b)`` of channel c.

    That pixel reads input rows ``m + dy - 1`` through kernel row ``ky = 3 - 2 dy + a`` (only
    ``0 <= ky < 4`` exist), and the same for columns; the 3x3 window holds the four taps each
    parity uses and zeros elsewhere."""
    cin, cout = w.shape[:2]
    k = w.new_zeros(2, 2, cout, cin, 3, 3)
    for a in range(2):
        for dy in range(3):
            ky = 3 - 2 * dy + a
            if not 0 <= ky < 4:
                continue
            for b in range(2):
                for dx in range(3):
                    kx = 3 - 2 * dx + b
                    if 0 <= kx < 4:
                        k[a, b, :, :, dy, dx] = w[:, :, ky, kx].t()
    return k.reshape(4 * cout, cin, 3, 3)


def interleave_parities(y: Tensor) -> Tensor:
    """``[N, 4C, H, W]`` parities (channel ``(2a + b) * C + c``) to the image ``[N, C, 2H, 2W]``,
    channels_last. In channels_last memory this moves runs of 2C values (pixel_shuffle on the
    other channel order took 3x as long here)."""
    n, c4, h, w = y.shape
    c = c4 // 4
    hwc = y.permute(0, 2, 3, 1).reshape(n, h, w, 2, 2 * c).permute(0, 1, 3, 2, 4).reshape(n, 2 * h, 2 * w, c)
    return hwc.permute(0, 3, 1, 2)


def version_key(*modules: nn.Module) -> tuple:
    """Changes whenever a parameter or buffer of ``modules`` is replaced or modified in place (an
    optimizer step, ``load_state_dict``, BatchNorm statistics): the key of a cache of weights
    derived from them."""
    return tuple((t.data_ptr(), t._version) for m in modules for t in (*m.parameters(), *m.buffers()))


def subpixel_transpose(x: Tensor, layer: nn.ConvTranspose2d, cache: dict) -> Tensor:
    """``layer(x)`` for a k4-s2-p1 transposed conv, computed as a 3x3 conv of its four output
    parities, then interleaved (the same values to float rounding; faster for a layer with few
    output channels on this CPU). ``cache`` keeps the rearranged weight until the layer's
    parameters change."""
    key = version_key(layer)
    if cache.get("subpixel", (None,))[0] != key:
        b = layer.bias
        cache["subpixel"] = (key, subpixel_weight(layer.weight.detach()), None if b is None else b.detach().repeat(4))
    _, weight, bias = cache["subpixel"]
    return interleave_parities(F.conv2d(x, weight, bias, 1, 1))


def linear_then_transpose(z: Tensor, linear: nn.Linear, layer: nn.ConvTranspose2d, c0: int, cache: dict) -> Tensor:
    """``layer(linear(z).reshape(-1, c0, 4, 4))`` as one Linear (both are linear maps), returned
    channels_last ``[N, C, 8, 8]``. The folded weight is the transposed conv applied to the
    Linear's columns; ``cache`` keeps it until either module's parameters change."""
    key = version_key(linear, layer)
    if cache.get("fold", (None,))[0] != key:
        # in float64, which autocast leaves alone: an fp32 fold however it is first called
        w = linear.weight.detach().double().t().reshape(-1, c0, 4, 4)  # one 4x4 map per input dimension
        bias = linear.bias.detach().double().reshape(1, c0, 4, 4)
        kernel = layer.weight.detach().double()
        cols = F.conv_transpose2d(w, kernel, None, 2, 1)  # [in, C, 8, 8]
        b = F.conv_transpose2d(bias, kernel, layer.bias.detach().double(), 2, 1)[0]
        # rows in (y, x, channel) order: the output is a channels_last image without a copy
        dtype = linear.weight.dtype
        cache["fold"] = (key, cols.permute(2, 3, 1, 0).reshape(-1, w.shape[0]).to(dtype).contiguous(),
                         b.permute(1, 2, 0).reshape(-1).to(dtype).contiguous())
    _, weight, bias = cache["fold"]
    c, hw = layer.out_channels, 8
    return F.linear(z, weight, bias).reshape(-1, hw, hw, c).permute(0, 3, 1, 2)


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
