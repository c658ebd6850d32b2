"""The shape and loss weights of a world model (:class:`ModelConfig`), and which settings each
method reads (its entry in the method registry, `leapt.methods`): plain data, so that code which
only names a task's settings needs no torch."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from leapt.methods import METHODS, PERSPECTIVE, reads

__all__ = ["METHODS", "PERSPECTIVE", "ModelConfig", "config_diff", "config_read"]


@dataclass
class ModelConfig:
    """Sizes and loss weights. Defaults are the CPU-sized model of SPEC §4."""

    channels: tuple[int, ...] = (16, 32, 64, 64)  #: conv channels per stage (64 -> 4 pixels)
    embed: int = 128  #: width of each modality embedding
    hidden: int = 128  #: MLP width and inference-network width
    s_dim: int = 16  #: Gaussian latent s (LEAPT) / z (baselines)
    h_groups: int = 1  #: one categorical group can hold an exact posterior over a few classes
    h_classes: int = 16
    heads: int = 4  #: transformer heads
    layers: int = 2  #: transformer layers
    max_len: int = 16  #: longest episode the transformer accepts
    unimix: float = 0.01  #: uniform floor on categorical probabilities
    kl_dyn: float = 0.5  #: KL balancing, dynamics side (s / z)
    kl_rep: float = 0.1  #: KL balancing, representation side (s / z)
    free_nats: float = 1.0  #: per step, for s / z
    h_kl_dyn: float = 2.0  #: h prior side: no free nats (the target KL after an answer is < 1 nat)
    h_kl_rep: float = 0.1
    h_rep_free: float = 1.0
    entropy_bonus: float = 20.0  #: weight on the batch-marginal entropy of q(h | y)
    confidence_bonus: float = 10.0  #: weight on minus the per-sample entropy of q(h | y) (20 collapsed to 2 codes, 5 stayed uniform)
    y_detach_s: bool = True  #: LEAPT: decode y from [stop-grad(s), h] (else s memorised y and h collapsed)
    prior_prev_h: bool = False  #: feed h_{t-1} to p(h_t | ...) (tasks whose hidden state moves with actions)
    h_prev_dropout: float = 0.5  #: dropout on h_{t-1} in the h prior when it is fed
    prior_feat: bool = False  #: LEAPT: the h prior also reads the inference network's output (the ego history)
    prior_prev_s: bool = True  #: LEAPT: the h prior reads s_{t-1} besides s_t
    y_drop: float = 0.5  #: Baseline-S: probability that an episode's y inputs are zeroed

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @staticmethod
    def from_dict(d: dict) -> ModelConfig:
        known = {f.name for f in fields(ModelConfig)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown model config fields {unknown}")
        d = dict(d)
        if "channels" in d:
            d["channels"] = tuple(d["channels"])
        return ModelConfig(**d)


def config_read(method: str, d: dict) -> dict:
    """The settings of config dict ``d`` that ``method`` (a world model or ``perspective``) reads
    (`leapt.methods.reads`: a change to any other leaves its trained models current), with fields
    added since ``d`` was written filled in at their defaults (a model made before a field existed
    was built as its default says). A dict that is not a config comes back as is, for the caller
    to report as different."""
    try:
        full = ModelConfig.from_dict(d).to_dict()
    except (TypeError, ValueError):
        return d
    read = set(reads(method))
    return {k: v for k, v in full.items() if k in read}


def config_diff(method: str, have: dict, want: dict) -> list[str]:
    """The settings ``method`` reads in which stored config ``have`` differs from ``want`` (the
    code's): empty when a model trained with ``have`` is current."""
    have, want = config_read(method, have), config_read(method, want)
    return sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
