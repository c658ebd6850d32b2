"""Visual perspective-taking d_chi(y, pose) -> x (paper eq. pt_learning) and belief PT by sampling.

d_chi is trained with summed squared error on robot tuples (y_t, robot pose_t, robot ego x_t), and
reads beside the pose any ``scene`` modality: state the robot knows that y does not show
(Table-Assembly: where it holds the table, which the human's view shows and y does not); it
shares no parameters with the world models, so they stay frozen by construction, and one d_chi per
task serves all four methods. At test the human pose (role ``other_pose``) replaces the robot pose.
Belief PT (paper §III-C): decode y-hat from each robot particle, render the human's view with
d_chi, and run the same world model's inference network and prior on those views, one stream per
particle (:class:`leapt.live.LiveBelief`).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from leapt.models.base import ModelConfig, flat_dim
from leapt.nets import ConvDecoder, MultiEncoder, image_target, mlp, output_to_image, sum_sq
from leapt.spec import ModalitySpec, by_role


class PerspectiveModel(nn.Module):
    """d_chi: task-complete observation and a pose to the ego images seen from that pose."""

    method = "perspective"

    def __init__(self, specs: list[ModalitySpec], cfg: ModelConfig):
        super().__init__()
        self.specs, self.cfg = list(specs), cfg
        self.complete_specs = by_role(specs, "complete")
        self.pose_specs = by_role(specs, "pose")
        self.scene_specs = by_role(specs, "scene")
        self.target_specs = [s for s in by_role(specs, "ego") if s.kind == "image"]
        if not (self.complete_specs and self.pose_specs and self.target_specs):
            raise ValueError("d_chi needs modalities with roles 'complete', 'pose' and an 'ego' image")
        c = cfg
        self.y_encoder = MultiEncoder(self.complete_specs, c.channels, c.embed, c.hidden)
        # the pose gets its own wide MLP so it cannot be ignored next to the image embedding
        self.pose_mlp = mlp(flat_dim(self.pose_specs) + flat_dim(self.scene_specs), c.embed, c.hidden, 2)
        self.fuse = mlp(2 * c.embed, c.hidden, c.hidden, 1)
        self.decoders = nn.ModuleDict({s.name: ConvDecoder(c.hidden, s.shape, c.channels) for s in self.target_specs})

    def forward(self, complete: dict[str, Tensor], pose: Tensor) -> dict[str, Tensor]:
        """``complete {name: [..., *shape]}`` (the task-complete observation and the scene
        modalities), ``pose [..., P]`` -> centred images ``[..., C, H, W]``."""
        condition = torch.cat([pose.float(), *self._scene(complete, pose.shape[:-1])], -1)
        z = self.fuse(torch.cat([self.y_encoder(complete), self.pose_mlp(condition)], -1))
        return {s.name: self.decoders[s.name](z) for s in self.target_specs}

    def _scene(self, inputs: dict[str, Tensor], lead: torch.Size) -> list[Tensor]:
        missing = [s.name for s in self.scene_specs if s.name not in inputs]
        if missing:
            raise KeyError(f"d_chi reads the scene state {missing} beside y; pass it with the task-complete observation")
        return [inputs[s.name].float().reshape(*lead, -1) for s in self.scene_specs]

    def pose_of(self, batch: dict[str, Tensor]) -> Tensor:
        lead = batch[self.pose_specs[0].name].shape[: -len(self.pose_specs[0].shape)]
        return torch.cat([batch[s.name].float().reshape(*lead, -1) for s in self.pose_specs], -1)

    def loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """Summed squared error of the robot's ego images from (y, robot pose)."""
        pred = self(batch, self.pose_of(batch))
        err = sum(sum_sq(pred[s.name], image_target(batch[s.name]), 3) for s in self.target_specs)
        loss = err.mean()
        return loss, {"loss": float(loss.detach()), "rec_x": float(loss.detach())}

    @torch.no_grad()
    def render(self, complete: dict[str, Tensor], pose: Tensor) -> dict[str, Tensor]:
        """uint8 views ``{name: [n, H, W, C]}`` of ``complete`` seen from ``pose [n, P]``."""
        return {k: output_to_image(v) for k, v in self(complete, pose).items()}
