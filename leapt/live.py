"""Live inference: one object per method that a session calls once per step.

``LiveBelief.observe(step)`` advances the robot's belief (N particles) using steps 1..t only and,
when a d_chi model and the human's pose are given, the belief perspective-taking streams: one
simulated human per particle, whose views d_chi renders from that particle's y-hat and whose
belief the same inference network and prior track. By default the human streams receive the
robot's message/query/action inputs; the caller overrides any of them per step with what the
human actually perceives (``observe(step, human=...)``; the tasks decide, see docs/MODELS.md).

Sampling uses the object's own random stream, so two objects never disturb each other and the
same seed gives the same particles.
"""

from __future__ import annotations

from collections.abc import Callable, Collection

import numpy as np
import torch
from torch import Tensor

from leapt.models.base import WorldModel
from leapt.nets import with_bf16_weights
from leapt.perspective import PerspectiveModel
from leapt.spec import by_role


def _as_batch(x, n: int = 1) -> Tensor:
    t = torch.as_tensor(np.asarray(x)) if not isinstance(x, Tensor) else x
    return t.unsqueeze(0).expand(n, *t.shape)


class LiveBelief:
    """Causal belief state of one method over an episode (call :meth:`reset` between episodes).

    ``n`` particles; ``track_human`` runs belief PT in every step (needs d_chi and the human pose);
    ``bf16`` autocasts the networks of a stochastic model (faster convs on CPUs with native bf16,
    slightly different samples; a deterministic model's one latent stays fp32);
    ``resample_streams``: True, False, or a predicate over a step's arrays saying at which steps;
    ``stream_prior_restarts``: the steps at which the human streams' prior starts over."""

    def __init__(self, model: WorldModel, perspective: PerspectiveModel | None = None, n: int = 32, seed: int = 0,
                 track_human: bool = True, bf16: bool = False,
                 resample_streams: bool | Callable[[dict], bool] = False, stream_prior_restarts: Collection[int] = ()):
        self.n, self.seed = n, seed
        model.eval()
        if perspective is not None:
            perspective.eval()
        # A deterministic model's N particles are N copies of one latent: compute one, hand out N
        # (Baseline-D decoded, rendered and tracked the same latent 32 times per step).
        self.m = 1 if getattr(model, "deterministic", False) else n
        # ... and that one latent runs in fp32: a batch of one is too small for bf16 to pay
        # (bench/inference.py: Baseline-D's step was slower under autocast than without)
        self.bf16 = bf16 and self.m > 1
        # under autocast, copies whose layer weights are already the bf16 values autocast would
        # cast them to at every call (the same bits, ~130 fewer casts per method and step)
        self.model = with_bf16_weights(model) if self.bf16 else model
        self.perspective = with_bf16_weights(perspective) if self.bf16 and perspective is not None else perspective
        # With a static hidden state (Fetch-Tool: the instruction never changes), a robot particle
        # whose discrete hypothesis h changes was a wrong hypothesis replaced by another: its
        # human stream is replaced by the stream of a particle that held the new hypothesis
        # (particle-filter resampling of the joint particle), so stream i always simulates a
        # human who has seen particle i's world. Not at a step into which an action moved the
        # hidden state (a predicate over the step's arrays then says which steps are safe).
        self.resample_streams = resample_streams
        # The steps (t) at which the human streams' prior takes its first-step path, reading no
        # previous latent, while their inference history is kept (the task decides: Table-Assembly
        # at t = 1, where the streams' inputs are unlike any the prior was trained on).
        self.stream_prior_restarts = frozenset(int(t) for t in stream_prior_restarts)
        self.track_human = track_human and perspective is not None
        self.input_names = [s.name for s in model.input_specs]
        self.pose_names = [s.name for s in by_role(model.specs, "pose")]
        self.other_pose_names = [s.name for s in by_role(model.specs, "other_pose")]
        self.view_names = [s.name for s in model.ego_targets if s.kind == "image"]
        # d_chi's scene inputs (state the robot knows that y does not show), from the last step
        self.scene_names = [s.name for s in perspective.scene_specs] if perspective is not None else []
        self._scene: dict[str, Tensor] = {}
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (optionally with a new seed)."""
        if seed is not None:
            self.seed = seed
        self._rng = torch.Generator().manual_seed(self.seed).get_state()
        self.robot = self.model.init_belief(self.m, streams=1)
        self.human = self.model.init_belief(self.m, streams=self.m)
        self.t = 0
        self._clear_cache()

    def _clear_cache(self) -> None:
        # Belief PT already decodes every robot particle and renders it from the human's pose;
        # sample_world / predict_human_view at the same step reuse those instead of decoding twice.
        self._worlds: dict | None = None  # y-hat of this step's particles, decoded once
        self._views: tuple[Tensor, dict] | None = None  # (human pose, d_chi views) of this step

    def _run(self, fn):
        with torch.random.fork_rng(devices=[]):
            torch.set_rng_state(self._rng)
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
                out = fn()
            self._rng = torch.get_rng_state()
        return out

    def observe(self, step: dict, human: dict | None = None) -> dict[str, Tensor]:
        """One step's arrays ``{name: array of spec.shape}`` (inputs, plus the human pose for
        belief PT); ``human`` replaces inputs of the human streams (e.g. the answers the robot
        heard, which the human did not receive). Returns the robot's belief particles."""
        missing = [k for k in self.input_names if k not in step]
        if missing:
            raise KeyError(f"observe() is missing inputs {missing}")
        missing = [k for k in self.scene_names if k not in step]
        if missing:
            raise KeyError(f"observe() is missing d_chi's scene inputs {missing}")
        self._scene = {k: torch.as_tensor(np.asarray(step[k])) for k in self.scene_names}

        def go():
            self._worlds, self._views = None, None
            inputs = {k: _as_batch(step[k]) for k in self.input_names}
            before = (self.robot.get("particles") or {}).get("h")
            self.robot = self.model.observe(self.robot, inputs)
            if self.track_human and all(k in step for k in self.other_pose_names) and self.other_pose_names:
                if before is not None and self._resamples(step):
                    self.human = self.model.select_streams(self.human, self._ancestors(before, self.robot["particles"]["h"]))
                self._observe_human(inputs, step, human or {})
            return self._take(self.robot["particles"], self.n)

        out = self._run(go)
        self.t += 1
        return out

    def _resamples(self, step: dict) -> bool:
        rule = self.resample_streams
        return bool(rule(step)) if callable(rule) else bool(rule)

    @staticmethod
    def _ancestors(before: Tensor, after: Tensor) -> Tensor:
        """Per particle, the stream to continue: its own if its h is unchanged, else a random one
        among the particles that held its new h at the previous step (its own if none did)."""
        same = (after[:, None, :] == before[None, :, :]).all(-1)  # [n, n]: after_i == before_j
        idx = torch.arange(after.shape[0])
        for i in torch.nonzero(~same[idx, idx]).flatten().tolist():
            pool = torch.nonzero(same[i]).flatten()
            if len(pool):
                idx[i] = pool[torch.randint(len(pool), ())]
        return idx

    def _human_pose(self, pose, n: int) -> Tensor:
        return _as_batch(pose, n).float().reshape(n, -1)

    def _observe_human(self, inputs: dict[str, Tensor], step: dict, overrides: dict) -> None:
        n = self.m
        pose = torch.cat([_as_batch(step[k], n).float().reshape(n, -1) for k in self.other_pose_names], -1)
        self._worlds = self.model.decode_world(self.robot["particles"])
        views = self.perspective.render(self._with_scene(self._worlds, n), pose)
        self._views = (pose[0], views)
        human = {k: v.expand(n, *v.shape[1:]) for k, v in inputs.items()}
        for k, v in overrides.items():
            if k not in human:
                raise KeyError(f"human-stream override {k!r} is not an inference input; inputs are {sorted(human)}")
            human[k] = _as_batch(v, n).to(human[k].dtype)
        human.update(views)
        # the human's own pose takes the place of the robot's in the human's inference inputs
        offset = 0
        for k in self.pose_names:
            d = int(np.prod(human[k].shape[1:]))
            human[k] = pose[:, offset : offset + d].reshape(human[k].shape)
            offset += d
        self.human = self.model.observe(self.human, human, first_step_prior=self.t in self.stream_prior_restarts)

    def _with_scene(self, worlds: dict[str, Tensor], n: int) -> dict[str, Tensor]:
        """d_chi's input: ``n`` decoded worlds and this step's scene state (the same for all)."""
        return {**worlds, **{k: _as_batch(v, n) for k, v in self._scene.items()}}

    def _need_step(self) -> None:
        if self.t == 0:
            raise RuntimeError("call observe() at least once before sampling")

    def sample_world(self, n: int | None = None) -> dict[str, Tensor]:
        """Task-complete samples ``{name: uint8 [n, H, W, C]}`` from the robot's belief."""
        self._need_step()
        k = self._count(n)
        if self._worlds is None:
            self._worlds = self._run(lambda: self.model.decode_world(self.robot["particles"]))
        return self._take(self._worlds, k)

    def predict_human_view(self, pose, n: int | None = None) -> dict[str, Tensor]:
        """What the human at ``pose`` sees (visual PT): ``{ego image name: uint8 [n, H, W, C]}``."""
        self._need_step()
        if self.perspective is None:
            raise RuntimeError("predict_human_view needs a perspective model (d_chi)")
        k = self._count(n)
        j = min(k, self.m)
        poses = self._human_pose(pose, j)
        if self._views is not None and torch.equal(self._views[0], poses[0]):
            return self._take(self._views[1], k)  # rendered in observe() already
        ys = self._take(self.sample_world(k), j)
        return self._take(self._run(lambda: self.perspective.render(self._with_scene(ys, j), poses)), k)

    def predict_human_belief(self, n: int | None = None) -> dict[str, Tensor]:
        """Task-complete samples from the simulated human's belief (belief PT), ``[n, ...]``."""
        if not self.track_human or self.human["t"] == 0:
            raise RuntimeError("predict_human_belief needs a perspective model and the human pose in every observe() step")
        k = self._count(n)
        parts = self._take(self.human["particles"], min(k, self.m))
        return self._take(self._run(lambda: self.model.decode_world(parts)), k)

    def _take(self, d: dict[str, Tensor], k: int) -> dict[str, Tensor]:
        """The first ``k`` particles of each tensor; one computed copy stands for all of them."""
        return {a: (b.expand(k, *b.shape[1:]) if b.shape[0] == 1 else b[:k]) for a, b in d.items()}

    def _count(self, n: int | None) -> int:
        k = self.n if n is None else n
        if not 1 <= k <= self.n:
            raise ValueError(f"asked for {k} samples; this LiveBelief holds {self.n} particles")
        return k

