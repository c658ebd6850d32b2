"""LEAPT: the decomposed latent z_t = [s_t, h_t] (paper eq. delbo).

- s_t Gaussian, q(s_t | v(x_1:t)) from the causal inference network over ego inputs (GRU or
  Transformer); prior p(s_1) = N(0, I), p(s_t | s_{t-1}, h_{t-1}, a_{t-1}).
- h_t categorical (straight-through, unimix), q(h_t | y_t) in training; prior
  p(h_t | s_t [, s_{t-1}], a_{t-1}, m_t, OR(m_1:t) [, h_{t-1}]) used at test. p(h_1 | s_1) is the same
  network with s_{t-1} = 0 and a first-step flag.
- x decoded from s, y from [s, h].

SPEC §4 fixes kept here: the prior reads the received answer and a running OR of all answers;
h_{t-1} is fed only where the task's hidden state moves with actions, and then with dropout;
no free nats on the h dynamics side; a bonus on the batch-marginal entropy of q(h | y).
"""

from __future__ import annotations

import torch
from torch import Tensor

from leapt.dists import Gaussian, OneHotCategorical, balanced_kl, marginal_entropy
from leapt.models.base import ModelConfig, WorldModel
from leapt.nets import MultiEncoder, mlp
from leapt.spec import ModalitySpec


def shift(x: Tensor) -> Tensor:
    """``[B, T, D]`` -> the previous step's value, zeros at t = 1."""
    return torch.cat([torch.zeros_like(x[:, :1]), x[:, :-1]], 1)


class LeaptModel(WorldModel):
    """LEAPT-GRU (``inference_kind='gru'``) or LEAPT-Transformer (``'transformer'``)."""

    def __init__(self, specs: list[ModalitySpec], cfg: ModelConfig, inference_kind: str):
        self.inference_kind = inference_kind
        super().__init__(specs, cfg)
        c = cfg
        self.h_dim = c.h_groups * c.h_classes
        self.inference = self._make_inference(self.encoder.out_dim)
        self.post_s = mlp(self.inference.out_dim, 2 * c.s_dim, c.hidden, 1)
        self.y_encoder = MultiEncoder(self.complete_specs, c.channels, c.embed, c.hidden)
        self.post_h = mlp(c.embed, self.h_dim, c.hidden, 1)
        self.prior_s = mlp(c.s_dim + self.h_dim + self.act_dim, 2 * c.s_dim, c.hidden, 2)
        prior_h_in = ((2 if c.prior_prev_s else 1) * c.s_dim + self.act_dim + 2 * self.msg_dim + 1 + (self.h_dim if c.prior_prev_h else 0)
                      + (self.inference.out_dim if c.prior_feat else 0))
        self.prior_h = mlp(prior_h_in, self.h_dim, c.hidden, 2)
        self.x_dec = self._make_decoders(self.ego_targets, c.s_dim)
        self.y_dec = self._make_decoders(self.complete_specs, c.s_dim + self.h_dim)

    def _cat(self, logits: Tensor) -> OneHotCategorical:
        return OneHotCategorical.from_logits(logits, self.cfg.h_groups, self.cfg.unimix)

    def h_prior(self, s: Tensor, s_prev: Tensor, h_prev: Tensor, act: Tensor, msg: Tensor, msg_or: Tensor, first: Tensor,
                feat: Tensor) -> OneHotCategorical:
        """p(h_t | s_t [, s_{t-1}], a_{t-1}, m_t, OR m_1:t [, h_{t-1}] [, v(x_1:t)]); all ``[..., D]``."""
        parts = [s, s_prev, act, msg, msg_or, first] if self.cfg.prior_prev_s else [s, act, msg, msg_or, first]
        if self.cfg.prior_prev_h:
            parts.append(h_prev)
        if self.cfg.prior_feat:
            parts.append(feat)
        return self._cat(self.prior_h(torch.cat(parts, -1)))

    def loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        c = self.cfg
        lead = self.lead_shape(batch)
        B, T = lead
        feat = self.inference(self.encoder(batch))
        q_s = Gaussian.from_params(self.post_s(feat))
        s = q_s.sample()
        q_h = self._cat(self.post_h(self.y_encoder(batch)))
        h = q_h.sample()
        act, msg = self.actions(batch, lead), self.messages(batch, lead)
        msg_or = torch.cummax(msg, 1).values if self.msg_dim else msg
        s_prev, h_prev = shift(s), shift(h)
        first = torch.zeros(B, T, 1)
        first[:, 0] = 1.0

        # KL for s: N(0, I) at t = 1, the learned transition after
        p_s = Gaussian.from_params(self.prior_s(torch.cat([s_prev, h_prev, act], -1)[:, 1:]))
        kl_s1, raw_s1 = balanced_kl(q_s_slice(q_s, 0, 1), Gaussian.standard(s[:, :1]), c.kl_dyn, c.kl_rep, c.free_nats, c.free_nats)
        kl_st, raw_st = balanced_kl(q_s_slice(q_s, 1, T), p_s, c.kl_dyn, c.kl_rep, c.free_nats, c.free_nats)
        kl_s = torch.cat([kl_s1, kl_st], 1)

        h_in = h_prev
        if c.prior_prev_h and self.training and c.h_prev_dropout > 0:  # stops the prior from copying h_{t-1}
            keep = (torch.rand(B, T, 1) >= c.h_prev_dropout).float()
            h_in = h_prev * keep
        p_h = self.h_prior(s, s_prev, h_in, act, msg, msg_or, first, feat)
        kl_h, raw_h = balanced_kl(q_h, p_h, c.h_kl_dyn, c.h_kl_rep, 0.0, c.h_rep_free)

        rec_x = self._recon(self.x_dec, self.ego_targets, s, batch)
        s_y = s.detach() if c.y_detach_s else s
        rec_y = self._recon(self.y_dec, self.complete_specs, torch.cat([s_y, h], -1), batch)
        ent = marginal_entropy(q_h.probs)
        q_ent = q_h.entropy().mean()
        # distinct codes (high marginal entropy) that are each used confidently (low per-sample
        # entropy): together a mutual-information bonus I(y; h) on q; the marginal term alone was
        # met by near-uniform q and left 6 tools on 3 codes here
        loss = (rec_x + rec_y + kl_s + kl_h).mean() - c.entropy_bonus * ent + c.confidence_bonus * q_ent
        metrics = {
            "loss": float(loss.detach()),
            "rec_x": float(rec_x.detach().mean()),
            "rec_y": float(rec_y.detach().mean()),
            "kl_s": float(torch.cat([raw_s1, raw_st], 1).mean()),
            "kl_h": float(raw_h.mean()),
            "ent_h": float(ent.detach()),  # batch-marginal entropy of q(h | y): codebook use
            "qent_h": float(q_ent.detach()),  # per-sample entropy: should fall
        }
        return loss, metrics

    def _belief(self, feat: Tensor, prev: dict | None, ctx: dict[str, Tensor]) -> dict[str, Tensor]:
        q_s = Gaussian.from_params(self.post_s(feat))
        s = q_s.sample_with(self.fixed_noise(ctx, "s", lambda: torch.randn_like(q_s.mean)))
        n = s.shape[0]
        if prev is None:
            s_prev, h_prev, first = torch.zeros_like(s), torch.zeros(n, self.h_dim), torch.ones(n, 1)
        else:
            s_prev, h_prev, first = prev["s"], prev["h"], torch.zeros(n, 1)
        p_h = self.h_prior(s, s_prev, h_prev, ctx["act"], ctx["msg"], ctx["msg_or"], first, feat)
        h = p_h.sample_gumbel(self.fixed_noise(ctx, "h", lambda: OneHotCategorical.gumbel_noise(tuple(p_h.probs.shape))))
        return {"s": s, "h": h}

    def world_latent(self, particles: dict[str, Tensor]) -> Tensor:
        return torch.cat([particles["s"], particles["h"]], -1)

    def posterior_world(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """Posterior reconstruction of y (s from q(s | x), h the mode of q(h | y)), ``[B, T, ...]``."""
        feat = self.inference(self.encoder(batch))
        s = Gaussian.from_params(self.post_s(feat)).mode()
        h = self._cat(self.post_h(self.y_encoder(batch))).mode()
        return {"s": s, "h": h}


def q_s_slice(q: Gaussian, a: int, b: int) -> Gaussian:
    """Steps a..b-1 of a ``[B, T, D]`` Gaussian."""
    return Gaussian(q.mean[:, a:b], q.std[:, a:b])
