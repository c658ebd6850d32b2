"""A fifth method that exists only for the tests: one module and one registry line.

Toy-Fifth: a stochastic filter built from the library's parts. One Gaussian latent z_t,
q(z_t | v(x_1:t)) from a forward GRU over the ego inputs (no y, no learnt transition: the prior is
N(0, I) at every step); x and y are decoded from z. It reads only the shared model settings.

`tests/test_toy_method.py` registers it with one line (:data:`ENTRY` under :data:`NAME` in
`leapt.methods.REGISTRY`) and trains, runs, evaluates and scores it without touching any other
module.
"""

from __future__ import annotations

from torch import Tensor

from leapt.dists import Gaussian, balanced_kl
from leapt.methods import SHARED, Method
from leapt.models.base import ModelConfig, WorldModel
from leapt.models.mssm import MSSMModel
from leapt.nets import mlp
from leapt.spec import ModalitySpec

NAME = "toy_fifth"
#: its registry line: the class, display name, colour (Okabe-Ito sky blue), the settings it reads
ENTRY = Method("toy_method:ToyFilter", "Toy-Fifth", (86, 180, 233), SHARED)


class ToyFilter(WorldModel):
    """Toy-Fifth: z_t ~ q(z_t | GRU(x_1:t)), prior N(0, I), x and y decoded from z."""

    inference_kind = "gru"

    def __init__(self, specs: list[ModalitySpec], cfg: ModelConfig):
        super().__init__(specs, cfg)
        self.inference = self._make_inference(self.encoder.out_dim)
        self.post_z = mlp(self.inference.out_dim, 2 * cfg.s_dim, cfg.hidden, 1)
        self.x_dec = self._make_decoders(self.ego_targets, cfg.s_dim)
        self.y_dec = self._make_decoders(self.complete_specs, cfg.s_dim)

    def _posterior(self, batch: dict[str, Tensor]) -> Gaussian:
        return Gaussian.from_params(self.post_z(self.inference(self.encoder(batch))))

    def loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        c = self.cfg
        q = self._posterior(batch)
        z = q.sample()
        kl, raw = balanced_kl(q, Gaussian.standard(z), c.kl_dyn, c.kl_rep, c.free_nats, c.free_nats)
        rec_x = self._recon(self.x_dec, self.ego_targets, z, batch)
        rec_y = self._recon(self.y_dec, self.complete_specs, z, batch)
        loss = (rec_x + rec_y + kl).mean()
        return loss, {"loss": float(loss.detach()), "rec_x": float(rec_x.detach().mean()),
                      "rec_y": float(rec_y.detach().mean()), "kl_z": float(raw.mean())}

    # the live filter step is Baseline-S's: sample z_t from q(z_t | feat) with the fixed noise
    _belief = MSSMModel._belief
    world_latent = MSSMModel.world_latent

    def posterior_world(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """The posterior latents the check table decodes, ``[B, T, ...]``."""
        return {"z": self._posterior(batch).mode()}
