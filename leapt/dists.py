"""Distribution heads with a tiny interface: ``sample()``, ``mode()``, ``kl(other)``, ``entropy()``.

KL terms are written out analytically (Gaussian–Gaussian, categorical–categorical) so the ELBO code
reads like the paper's equations; tests check them against ``torch.distributions``.
All arithmetic here runs in fp32, even under bf16 autocast (losses stay fp32).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

MIN_STD = 0.1  # keeps the Gaussian KL bounded early in training (Dreamer-style floor)


class Gaussian:
    """Diagonal Gaussian over the last dimension."""

    def __init__(self, mean: Tensor, std: Tensor):
        self.mean = mean.float()
        self.std = std.float()

    @staticmethod
    def from_params(params: Tensor, min_std: float = MIN_STD) -> Gaussian:
        """Split ``[..., 2D]`` network output into mean and a softplus std floored at ``min_std``."""
        mean, raw = params.float().chunk(2, dim=-1)
        return Gaussian(mean, F.softplus(raw) + min_std)

    @staticmethod
    def standard(like: Tensor) -> Gaussian:
        """N(0, I) with the shape of ``like``."""
        return Gaussian(torch.zeros_like(like, dtype=torch.float32), torch.ones_like(like, dtype=torch.float32))

    def sample(self) -> Tensor:
        """Reparameterised sample."""
        return self.mean + self.std * torch.randn_like(self.mean)

    def sample_with(self, eps: Tensor) -> Tensor:
        """The sample for fixed standard-normal noise ``eps`` (a particle's identity across steps)."""
        return self.mean + self.std * eps

    def mode(self) -> Tensor:
        return self.mean

    def detach(self) -> Gaussian:
        return Gaussian(self.mean.detach(), self.std.detach())

    def kl(self, other: Gaussian) -> Tensor:
        """KL(self || other), summed over the last dimension."""
        var_ratio = (self.std / other.std) ** 2
        mahal = ((self.mean - other.mean) / other.std) ** 2
        return 0.5 * (var_ratio + mahal - 1.0 - torch.log(var_ratio)).sum(-1)

    def entropy(self) -> Tensor:
        return (0.5 * math.log(2 * math.pi * math.e) + torch.log(self.std)).sum(-1)


class OneHotCategorical:
    """``groups`` independent categoricals over ``classes``, with unimix and straight-through samples.

    ``logits`` has shape ``[..., groups, classes]``; samples are flattened to ``[..., groups*classes]``.
    """

    def __init__(self, logits: Tensor, unimix: float = 0.01):
        probs = torch.softmax(logits.float(), dim=-1)
        if unimix > 0:  # 1% uniform floor: no class ever gets probability 0 (KL stays finite)
            probs = (1 - unimix) * probs + unimix / probs.shape[-1]
        self.probs = probs
        self.logp = torch.log(probs)

    @staticmethod
    def from_logits(flat: Tensor, groups: int, unimix: float = 0.01) -> OneHotCategorical:
        """Reshape ``[..., groups*classes]`` network output into groups."""
        return OneHotCategorical(flat.unflatten(-1, (groups, -1)), unimix)

    def sample(self) -> Tensor:
        """One-hot sample with straight-through gradient to the probabilities."""
        idx = torch.multinomial(self.probs.reshape(-1, self.probs.shape[-1]), 1)
        hard = F.one_hot(idx.squeeze(-1), self.probs.shape[-1]).reshape(self.probs.shape).float()
        return (hard + self.probs - self.probs.detach()).flatten(-2)

    def sample_gumbel(self, gumbel: Tensor) -> Tensor:
        """Gumbel-max sample for fixed noise ``gumbel`` ``[..., groups, classes]``: an exact draw
        from ``probs`` that, with the same noise at every step, keeps a particle on its code while
        the probabilities allow it (so a human stream follows one robot hypothesis)."""
        idx = (self.logp + gumbel).argmax(-1)
        return F.one_hot(idx, self.probs.shape[-1]).float().flatten(-2)

    @staticmethod
    def gumbel_noise(shape: tuple[int, ...]) -> Tensor:
        """Standard Gumbel noise from torch's current random stream."""
        u = torch.rand(shape).clamp(1e-9, 1 - 1e-9)
        return -torch.log(-torch.log(u))

    def mode(self) -> Tensor:
        hard = F.one_hot(self.probs.argmax(-1), self.probs.shape[-1]).float()
        return hard.flatten(-2)

    def detach(self) -> OneHotCategorical:
        out = object.__new__(OneHotCategorical)
        out.probs, out.logp = self.probs.detach(), self.logp.detach()
        return out

    def kl(self, other: OneHotCategorical) -> Tensor:
        """KL(self || other), summed over groups."""
        return (self.probs * (self.logp - other.logp)).sum((-1, -2))

    def entropy(self) -> Tensor:
        return -(self.probs * self.logp).sum((-1, -2))


def balanced_kl(post, prior, dyn_scale: float, rep_scale: float, dyn_free: float, rep_free: float) -> tuple[Tensor, Tensor]:
    """KL balancing (DreamerV3): the dynamics term trains the prior towards a stopped-gradient
    posterior, the representation term the posterior towards a stopped-gradient prior; each is
    clipped below at its free nats. Returns (loss per element, raw KL per element)."""
    dyn = post.detach().kl(prior)
    rep = post.kl(prior.detach())
    loss = dyn_scale * torch.clamp(dyn, min=dyn_free) + rep_scale * torch.clamp(rep, min=rep_free)
    return loss, dyn.detach()


def marginal_entropy(probs: Tensor) -> Tensor:
    """Entropy of the categorical averaged over all leading dims (``probs [..., groups, classes]``),
    summed over groups: the codebook-usage bonus that stops q(h | y) collapsing to one code."""
    p = probs.reshape(-1, *probs.shape[-2:]).mean(0)
    return -(p * torch.log(p.clamp_min(1e-8))).sum()
