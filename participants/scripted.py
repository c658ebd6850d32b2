"""A scripted, Bayes-rational participant with seeded human-like variation.

It answers what a truthful person in its seat would (``prompt.honest_answer``, which says
``cannot_see`` when the seat cannot see), then, with the configured probabilities, answers wrongly
or at a coarser granularity than asked, and takes a log-normal response time. Every draw comes from
a generator seeded by (participant seed, task, episode, step, query), so the same seed gives the
same answers and times at the same queries, whatever was asked before.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from participants.base import CANNOT_SEE, NOTHING, Participant, QueryPrompt, Response


@dataclass(frozen=True)
class ScriptedParams:
    """How a scripted participant varies. All zeros but the times: a perfectly rational answerer."""

    seed: int = 0
    """Per-participant seed; different seeds give different people."""
    rt_median: float = 1.5
    """Median response time in seconds (log-normal)."""
    rt_sigma: float = 0.35
    """Log-normal shape: standard deviation of log(response time)."""
    rt_min: float = 0.25
    """No one answers faster than this (seconds); times are clipped below."""
    coarse_rate: float = 0.0
    """Probability of answering with a coarser answer than asked (when one exists)."""
    error_rate: float = 0.0
    """Probability of a wrong answer, uniform over the other options except "nothing"."""

    def __post_init__(self) -> None:
        for name in ("coarse_rate", "error_rate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be within [0, 1], got {v}")
        if self.rt_median <= 0 or self.rt_sigma < 0 or self.rt_min < 0:
            raise ValueError("rt_median must be > 0, rt_sigma and rt_min >= 0")

    @classmethod
    def individual(cls, seed: int, *, error_rate: float = 0.03, coarse_rate: float = 0.1,
                   rt_median: float = 1.5) -> ScriptedParams:
        """Parameters of one person drawn around population values, seeded by ``seed``.

        Median times vary ±30% between people (log-normal), error and coarse-answer rates
        are drawn from Beta distributions with the given means (concentration 20).
        """
        rng = np.random.default_rng([seed, 0x5EED])

        def beta(mean: float) -> float:
            if mean <= 0.0 or mean >= 1.0:
                return mean
            return float(rng.beta(20 * mean, 20 * (1 - mean)))

        return cls(seed=seed, rt_median=float(rt_median * math.exp(rng.normal(0.0, 0.3))),
                   rt_sigma=float(rng.uniform(0.25, 0.45)), coarse_rate=beta(coarse_rate),
                   error_rate=beta(error_rate))


def _crc(s: str) -> int:
    return zlib.crc32(s.encode("utf-8"))


class ScriptedParticipant(Participant):
    """A Bayes-rational answerer with seeded human-like variation (see :class:`ScriptedParams`)."""

    def __init__(self, participant_id: str, params: ScriptedParams | None = None) -> None:
        self.participant_id = participant_id
        self.params = params or ScriptedParams()

    def _rng(self, prompt: QueryPrompt) -> np.random.Generator:
        key = [self.params.seed & 0xFFFFFFFF, _crc(prompt.task), prompt.episode, prompt.step,
               _crc(prompt.query)]
        return np.random.default_rng(key)

    def choose(self, prompt: QueryPrompt, rng: np.random.Generator) -> str:
        """The answer symbol: honest, or (by chance) wrong or coarser."""
        honest = prompt.honest_answer
        p = self.params
        u_err, u_coarse = rng.random(), rng.random()
        if honest in (NOTHING, CANNOT_SEE):
            return honest  # a person who cannot see says so
        if u_err < p.error_rate:
            others = [o.symbol for o in prompt.options if o.symbol not in (honest, NOTHING)]
            if others:
                return others[int(rng.integers(len(others)))]
        if u_coarse < p.coarse_rate:
            offered = {o.symbol for o in prompt.options}
            try:
                coarser = [s for s in prompt.option(honest).coarser if s in offered]
            except KeyError:
                coarser = []
            if coarser:
                return coarser[int(rng.integers(len(coarser)))]
        return honest

    def answer(self, prompt: QueryPrompt) -> Response:
        """Answer ``prompt``; the response time is simulated, not waited."""
        rng = self._rng(prompt)
        p = self.params
        rt = float(rng.lognormal(math.log(p.rt_median), p.rt_sigma)) if p.rt_sigma > 0 else p.rt_median
        symbol = self.choose(prompt, rng)
        return Response(symbol=symbol, response_time=round(max(rt, p.rt_min), 6))
