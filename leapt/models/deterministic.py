"""Baseline-D: the MSSM with a deterministic latent.

z_t = u(x_1:t) from the same causal bi-GRU over ego inputs only: its encoder never sees the
task-complete images (a defect of the paper's code, SPEC §9). No prior, no KL; the loss is the
summed reconstruction error of x and y. Its N "particles" are N copies of the one z_t.
"""

from __future__ import annotations

from torch import Tensor

from leapt.models.base import ModelConfig, WorldModel
from leapt.nets import mlp
from leapt.spec import ModalitySpec


class DeterministicModel(WorldModel):
    inference_kind = "bigru"
    deterministic = True  #: every particle is the same latent (LiveBelief computes one)

    def __init__(self, specs: list[ModalitySpec], cfg: ModelConfig):
        super().__init__(specs, cfg)
        c = cfg
        self.inference = self._make_inference(c.embed)
        self.head = mlp(self.inference.out_dim, c.s_dim, c.hidden, 1)
        self.x_dec = self._make_decoders(self.ego_targets, c.s_dim)
        self.y_dec = self._make_decoders(self.complete_specs, c.s_dim)

    def loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        z = self.head(self.inference(self.encoder(batch)))
        rec_x = self._recon(self.x_dec, self.ego_targets, z, batch)
        rec_y = self._recon(self.y_dec, self.complete_specs, z, batch)
        loss = (rec_x + rec_y).mean()
        return loss, {"loss": float(loss.detach()), "rec_x": float(rec_x.detach().mean()), "rec_y": float(rec_y.detach().mean())}

    def _belief(self, feat: Tensor, prev: dict | None, ctx: dict[str, Tensor]) -> dict[str, Tensor]:
        return {"z": self.head(feat)}

    def world_latent(self, particles: dict[str, Tensor]) -> Tensor:
        return particles["z"]

    def posterior_world(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        return {"z": self.head(self.inference(self.encoder(batch)))}
