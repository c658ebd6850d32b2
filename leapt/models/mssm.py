"""Baseline-S: the standard stochastic MSSM (paper eq. elbo).

One Gaussian z_t; q(z_t | u(x_1:t, y_1:t)) from a causal bi-GRU (forward over 1..t, backward over
the same window t..1) whose input is the ego embedding and the task-complete embedding, the latter
zeroed for a random half of the training episodes and always at test. Prior p(z_1) = N(0, I),
p(z_t | z_{t-1}, a_{t-1}). x and y are both decoded from z. It receives the same answer inputs as
LEAPT (they are part of the ego inputs), so the comparison is fair (SPEC §4).
"""

from __future__ import annotations

import torch
from torch import Tensor

from leapt.dists import Gaussian, balanced_kl
from leapt.models.base import ModelConfig, WorldModel
from leapt.models.leapt import q_s_slice, shift
from leapt.nets import MultiEncoder, mlp
from leapt.spec import ModalitySpec


class MSSMModel(WorldModel):
    """Baseline-S (``stochastic=True``) and, via :class:`DeterministicModel`, Baseline-D."""

    inference_kind = "bigru"

    def __init__(self, specs: list[ModalitySpec], cfg: ModelConfig):
        super().__init__(specs, cfg)
        c = cfg
        self.y_encoder = MultiEncoder(self.complete_specs, c.channels, c.embed, c.hidden)
        self.inference = self._make_inference(2 * c.embed)
        self.post_z = mlp(self.inference.out_dim, 2 * c.s_dim, c.hidden, 1)
        self.prior_z = mlp(c.s_dim + self.act_dim, 2 * c.s_dim, c.hidden, 2)
        self.x_dec = self._make_decoders(self.ego_targets, c.s_dim)
        self.y_dec = self._make_decoders(self.complete_specs, c.s_dim)

    def _features(self, batch: dict[str, Tensor], drop: bool) -> Tensor:
        e = self.encoder(batch)
        y = self.y_encoder(batch)
        if drop:  # zero the task-complete input for a random subset of episodes
            keep = (torch.rand(e.shape[0], 1, 1) >= self.cfg.y_drop).float()
            y = y * keep
        return self.inference(torch.cat([e, y], -1))

    def loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        c = self.cfg
        lead = self.lead_shape(batch)
        T = lead[1]
        q = Gaussian.from_params(self.post_z(self._features(batch, drop=self.training)))
        z = q.sample()
        act = self.actions(batch, lead)
        p = Gaussian.from_params(self.prior_z(torch.cat([shift(z), act], -1)[:, 1:]))
        kl1, raw1 = balanced_kl(q_s_slice(q, 0, 1), Gaussian.standard(z[:, :1]), c.kl_dyn, c.kl_rep, c.free_nats, c.free_nats)
        klt, rawt = balanced_kl(q_s_slice(q, 1, T), p, c.kl_dyn, c.kl_rep, c.free_nats, c.free_nats)
        rec_x = self._recon(self.x_dec, self.ego_targets, z, batch)
        rec_y = self._recon(self.y_dec, self.complete_specs, z, batch)
        loss = (rec_x + rec_y + torch.cat([kl1, klt], 1)).mean()
        return loss, {
            "loss": float(loss.detach()),
            "rec_x": float(rec_x.detach().mean()),
            "rec_y": float(rec_y.detach().mean()),
            "kl_z": float(torch.cat([raw1, rawt], 1).mean()),
        }

    def encode_step(self, inputs: dict[str, Tensor]) -> Tensor:
        e = self.encoder(inputs)
        return torch.cat([e, torch.zeros_like(e)], -1)  # y is never available at test

    def _belief(self, feat: Tensor, prev: dict | None, ctx: dict[str, Tensor]) -> dict[str, Tensor]:
        q = Gaussian.from_params(self.post_z(feat))
        return {"z": q.sample_with(self.fixed_noise(ctx, "z", lambda: torch.randn_like(q.mean)))}

    def world_latent(self, particles: dict[str, Tensor]) -> Tensor:
        return particles["z"]

    def posterior_world(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """Posterior reconstruction latents with y available, ``[B, T, ...]``."""
        return {"z": Gaussian.from_params(self.post_z(self._features(batch, drop=False))).mode()}
