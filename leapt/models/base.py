"""What the four methods share: the config, the modality bookkeeping, decoders and the live interface.

A model sees a batch as ``{name: Tensor [B, T, *shape]}`` (images uint8, vectors float). Inference
inputs are the roles ``ego`` + ``pose`` + ``message`` + ``query`` + ``action``; the task-complete
observation y is role ``complete``. Roles ``other_*``, ``label`` and ``truth`` are never inputs.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from leapt.config import ModelConfig
from leapt.inference import build_inference
from leapt.nets import ConvDecoder, MultiEncoder, image_target, mlp, output_to_image, sum_sq
from leapt.spec import ModalitySpec

INPUT_ROLES = ("ego", "pose", "message", "query", "action")


def flat_dim(specs: list[ModalitySpec]) -> int:
    return sum(int(math.prod(s.shape)) for s in specs)


class WorldModel(nn.Module):
    """Base class. Subclasses define ``loss(batch)`` and ``_belief(feat, prev, inputs)``."""

    method: str = ""  #: its name in the method registry (set by `leapt.models.build_model`)
    inference_kind: str = "gru"

    def __init__(self, specs: list[ModalitySpec], cfg: ModelConfig):
        super().__init__()
        self.specs, self.cfg = list(specs), cfg
        self.input_specs = [s for s in specs if s.role in INPUT_ROLES and s.kind != "index"]
        self.ego_targets = [s for s in specs if s.role == "ego"]
        self.complete_specs = [s for s in specs if s.role == "complete"]
        self.message_specs = [s for s in specs if s.role == "message"]
        self.action_specs = [s for s in specs if s.role == "action"]
        if not [s for s in self.ego_targets if s.kind == "image"]:
            raise ValueError("the task declares no ego image (role 'ego'); the models need one")
        if not self.complete_specs:
            raise ValueError("the task declares no task-complete observation (role 'complete')")
        self.msg_dim = flat_dim(self.message_specs)
        self.act_dim = flat_dim(self.action_specs)
        self.encoder = MultiEncoder(self.input_specs, cfg.channels, cfg.embed, cfg.hidden)

    # ----- pieces used by subclasses -------------------------------------------------------------
    def _make_inference(self, in_dim: int) -> nn.Module:
        c = self.cfg
        return build_inference(self.inference_kind, in_dim, c.hidden, c.heads, c.layers, c.max_len)

    def _make_decoders(self, specs: list[ModalitySpec], in_dim: int) -> nn.ModuleDict:
        c = self.cfg
        return nn.ModuleDict(
            {
                s.name: ConvDecoder(in_dim, s.shape, c.channels) if s.kind == "image" else mlp(in_dim, flat_dim([s]), c.hidden, 2)
                for s in specs
            }
        )

    @staticmethod
    def _recon(decoders: nn.ModuleDict, specs: list[ModalitySpec], lat: Tensor, batch: dict[str, Tensor]) -> Tensor:
        """Summed squared error of every decoded modality, per [B, T] element."""
        total = 0.0
        for s in specs:
            pred = decoders[s.name](lat)
            if s.kind == "image":
                total = total + sum_sq(pred, image_target(batch[s.name]), 3)
            else:
                total = total + sum_sq(pred, batch[s.name].float().reshape(*lat.shape[:-1], -1), 1)
        return total

    def _vectors(self, specs: list[ModalitySpec], batch: dict[str, Tensor], lead: tuple[int, ...]) -> Tensor:
        if not specs:
            return torch.zeros(*lead, 0)
        return torch.cat([batch[s.name].float().reshape(*lead, -1) for s in specs], -1)

    def messages(self, batch: dict[str, Tensor], lead: tuple[int, ...]) -> Tensor:
        return self._vectors(self.message_specs, batch, lead)

    def actions(self, batch: dict[str, Tensor], lead: tuple[int, ...]) -> Tensor:
        return self._vectors(self.action_specs, batch, lead)

    def lead_shape(self, batch: dict[str, Tensor]) -> tuple[int, ...]:
        s = self.input_specs[0]
        x = batch[s.name]
        return tuple(x.shape[: x.dim() - len(s.shape)])

    # ----- training -------------------------------------------------------------------------------
    def loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """Negative ELBO (plus regularisers), averaged over batch and time; metrics as floats."""
        raise NotImplementedError

    # ----- live inference -------------------------------------------------------------------------
    def init_belief(self, n: int, streams: int = 1) -> dict:
        """Empty causal state for ``n`` particles; ``streams`` is 1 (one observation stream shared
        by all particles: the robot) or ``n`` (one stream per particle: simulated human views)."""
        return {"inf": self.inference.init_state(streams), "prev": None, "msg_or": None, "n": n, "t": 0, "noise": {}}

    @torch.no_grad()
    def observe(self, state: dict, inputs: dict[str, Tensor], first_step_prior: bool = False) -> dict:
        """Advance the belief by one step. ``inputs`` holds ``{name: [streams, *shape]}`` for the
        input roles; returns the new state whose ``particles`` are ``[n, ...]`` latents.
        ``first_step_prior``: the prior reads no previous latent (its path at t = 0); the
        inference network keeps its history."""
        e = self.encode_step(inputs)
        feat, inf = self.inference.step(e, state["inf"])
        n = state["n"]
        feat = feat.expand(n, -1) if feat.shape[0] == 1 else feat
        lead = (e.shape[0],)
        msg = self.messages(inputs, lead).expand(n, -1) if self.msg_dim else torch.zeros(n, 0)
        msg_or = msg if state["msg_or"] is None else torch.maximum(state["msg_or"], msg)
        act = self.actions(inputs, lead).expand(n, -1) if self.act_dim else torch.zeros(n, 0)
        # sampling noise is drawn once per particle and episode and kept (`noise`): particle i is
        # the same hypothesis at every step, so belief-PT stream i follows one robot particle
        noise = dict(state.get("noise") or {})
        prev = None if first_step_prior else state["prev"]
        particles = self._belief(feat, prev, {"msg": msg, "msg_or": msg_or, "act": act, "noise": noise})
        return {"inf": inf, "prev": particles, "msg_or": msg_or, "n": n, "t": state["t"] + 1, "particles": particles,
                "noise": noise}

    def select_streams(self, state: dict, idx: Tensor) -> dict:
        """A belief state whose stream i continues stream ``idx[i]`` (its history: inference state,
        last particles, dialogue summary); each stream keeps its own sampling noise."""
        out = dict(state)
        out["inf"] = self.inference.select_state(state["inf"], idx)
        for key in ("prev", "particles"):
            if state.get(key) is not None:
                out[key] = {k: v[idx] for k, v in state[key].items()}
        if state.get("msg_or") is not None and state["msg_or"].shape[0] == len(idx):
            out["msg_or"] = state["msg_or"][idx]
        return out

    @staticmethod
    def fixed_noise(ctx: dict, key: str, make) -> Tensor:
        """The episode's noise ``key`` of every particle, drawn by ``make()`` on first use."""
        noise = ctx.setdefault("noise", {})
        if key not in noise:
            noise[key] = make()
        return noise[key]

    def encode_step(self, inputs: dict[str, Tensor]) -> Tensor:
        """Embedding of one step's inference inputs, ``[streams, E]``."""
        return self.encoder(inputs)

    def _belief(self, feat: Tensor, prev: dict | None, ctx: dict[str, Tensor]) -> dict[str, Tensor]:
        raise NotImplementedError

    def world_latent(self, particles: dict[str, Tensor]) -> Tensor:
        """The latent the y decoder reads."""
        raise NotImplementedError

    @torch.no_grad()
    def decode_world(self, particles: dict[str, Tensor]) -> dict[str, Tensor]:
        """Task-complete samples ``{name: [n, *shape]}`` (images uint8) from belief particles."""
        lat = self.world_latent(particles)
        out = {}
        for s in self.complete_specs:
            pred = self.y_dec[s.name](lat)
            out[s.name] = output_to_image(pred) if s.kind == "image" else pred.reshape(-1, *s.shape)
        return out
