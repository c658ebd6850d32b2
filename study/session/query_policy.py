"""Information-gain query policies: the robot asks what its own perspective taking says is worth asking.

At every step, for every candidate query q, the expected information gain about the hidden state
K (the task's label classes) is the mutual information between K and the answer A:

    IG(q) = H(b) - sum_a P(a) H(b | a) = sum_k sum_a b_k P(a | k, q) log[P(a | k, q) / P(a)]

with the robot's belief b over the classes, the participant model

    P(a | k, q) = v * L_q(a | k) + (1 - v) * [a = blind(q)]

(v: the probability that the human can see the hidden thing; blind(q): "nothing" in Fetch-Tool,
"cannot_see" in Table-Assembly; L_q: the scripted participants' answer model, an honest answer
turned wrong with the error rate and coarser with the coarse-answer rate,
participants/scripted.py) and P(a) = sum_k b_k P(a | k, q). The robot asks
argmax_q IG(q) - cost when that is positive, and otherwise acts on its belief (docs/MODELS.md,
"Query policies").

Where b and v come from (the policy's `belief` option):

- a method (e.g. "leapt_transformer"): b is the histogram of the world classifier's labels on the
  method's `sample_world` particles; v is Cohen's kappa between those labels and the ego
  classifier's labels on `predict_human_view` at the human's pose (the model's own prediction of
  what the human sees, not the simulator's), clipped to [0, 1];
- "bayes": b is the exact posterior `truth.robot_belief` and v the simulator's visibility
  `truth.visible["human"]` (the reference policy).

A session's query design (the policy of each condition, the human's poses, the per-episode rows
and what session.json records of it) is study.session.design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from study.tasks import make_policy
from study.tasks.base import Task
from study.tasks.robot import CANNOT_SEE, NONE, NOTHING, RobotPolicy
from study.tasks.types import Step
from study.tasks.vocab import Vocab

if TYPE_CHECKING:  # torch: the protocol loader imports this module and stays without it
    from leapt.live import LiveBelief
    from study.instrument.classifiers import Classifier

#: The population means the scripted participants are drawn around
#: (participants.scripted.ScriptedParams.individual); the robot does not know each person's own.
POPULATION_ERROR_RATE = 0.03
POPULATION_COARSE_RATE = 0.1
DEFAULT_QUERY_COST = 0.1  # nats
BELIEF_BAYES = "bayes"
POLICIES = ("scripted", "information_gain")
EPISODE_MEASURES = ("queries_asked", "useless_queries", "steps_to_act", "correct_action")


# ---- the formula -----------------------------------------------------------------------------
def entropy(p: np.ndarray) -> float:
    """Shannon entropy in nats of a distribution (zeros ignored)."""
    p = np.asarray(p, dtype=np.float64)
    p = p[p > 0]
    return float(-(p * np.log(p)).sum())


def answer_model(vocab: Vocab, query: str, honest: list[str], error_rate: float,
                 coarse_rate: float) -> tuple[list[str], np.ndarray]:
    """The scripted participants' answer model for a human who sees the hidden thing.

    `honest[k]` is the honest answer to `query` when the hidden state is class k. Returns the
    answer symbols (the query's options) and L [K, A]: with probability `error_rate` a wrong
    answer, uniform over the other options except "nothing"; otherwise with probability
    `coarse_rate` one of the honest answer's coarser answers offered (uniform); else the honest one
    (the order of draws in ScriptedParticipant.choose).
    """
    options = list(vocab.options[query])
    lik = np.zeros((len(honest), len(options)))
    for k, h in enumerate(honest):
        others = [o for o in options if o not in (h, NOTHING)]
        p_err = error_rate if others else 0.0
        for o in others:
            lik[k, options.index(o)] += p_err / len(others)
        coarser = [s for s in vocab.coarser.get(h, ()) if s in options]
        p_coarse = (1.0 - p_err) * coarse_rate if coarser else 0.0
        for s in coarser:
            lik[k, options.index(s)] += p_coarse / len(coarser)
        lik[k, options.index(h)] += 1.0 - p_err - p_coarse
    return options, lik


def expected_gain(belief: np.ndarray, lik: np.ndarray, visibility: float, blind: int) -> float:
    """IG = I(K; A) in nats, with P(a | k) = v L[k, a] + (1 - v) [a = blind]."""
    b = np.asarray(belief, dtype=np.float64)
    b = b / b.sum()
    v = float(np.clip(visibility, 0.0, 1.0))
    p_ak = v * np.asarray(lik, dtype=np.float64)
    p_ak[:, blind] += 1.0 - v
    p_a = b @ p_ak
    joint = b[:, None] * p_ak
    ratio = np.divide(p_ak, p_a[None, :], out=np.ones_like(p_ak), where=(p_ak > 0) & (p_a[None, :] > 0))
    return max(0.0, float((joint * np.log(ratio)).sum()))


def kappa_visibility(world_labels: np.ndarray, ego_labels: np.ndarray, k: int) -> float:
    """How far the predicted human views show the hidden thing: Cohen's kappa between each
    particle's world label and the ego classifier's label on that particle's predicted view,
    clipped to [0, 1].

    A view that shows the hidden thing is read by the ego classifier as the particle's own
    class (agreement 1); a view that does not (the monitor's back, the tabletop from above)
    gives labels unrelated to the particle's world, agreeing only by chance, sum_k p_w(k) p_e(k).
    Kappa removes that chance part. When both label sets are one and the same class (chance
    agreement 1) the raw agreement is returned; the belief is then settled and every gain 0.
    """
    w, e = np.asarray(world_labels), np.asarray(ego_labels)
    if len(w) == 0 or len(w) != len(e):
        raise ValueError("kappa_visibility needs one ego label per world label")
    agree = float((w == e).mean())
    pw = np.bincount(w, minlength=k)[:k] / len(w)
    pe = np.bincount(e, minlength=k)[:k] / len(e)
    chance = float(pw @ pe)
    if chance > 1.0 - 1e-9:
        return agree
    return float(np.clip((agree - chance) / (1.0 - chance), 0.0, 1.0))


# ---- where the belief comes from -------------------------------------------------------------
@dataclass(frozen=True)
class Reading:
    """What a belief source says at one step: belief over the task's classes, P(human can see)."""

    belief: np.ndarray
    visibility: float


class BeliefSource(Protocol):
    """Reads the robot's belief and the human's visibility at a step."""

    def read(self, step: Step) -> Reading: ...


class BayesSource:
    """The exact reference: `truth.robot_belief` and the simulator's `truth.visible["human"]`."""

    def read(self, step: Step) -> Reading:
        return Reading(np.asarray(step.truth.robot_belief, dtype=np.float64), float(step.truth.visible["human"]))


class ModelSource:
    """A method's own samples: world-classifier labels of `sample_world` (the belief) and the
    kappa between them and the ego classifier's labels of `predict_human_view` at the human's pose."""

    def __init__(self, live: LiveBelief, world_clf: Classifier, ego_clf: Classifier, k: int) -> None:
        self.live, self.world_clf, self.ego_clf, self.k = live, world_clf, ego_clf, k

    def read(self, step: Step) -> Reading:
        if self.live.t != step.t + 1:
            raise RuntimeError(f"the model belief has seen {self.live.t} steps, the policy acts on step {step.t}; "
                               "observe every step before the policy acts")
        world = np.asarray(self.world_clf.predict(np.asarray(self.live.sample_world()["world_image"])))
        views = self.live.predict_human_view(step.poses["human"])
        ego = np.asarray(self.ego_clf.predict(np.asarray(next(iter(views.values())))))
        belief = np.bincount(world, minlength=self.k)[: self.k].astype(np.float64) / len(world)
        return Reading(belief, kappa_visibility(world, ego, self.k))


# ---- the policies ----------------------------------------------------------------------------
@dataclass
class Decision:
    """One step's choice, for the recording: each candidate's gain, the query chosen (or "none")
    and the action."""

    t: int
    gains: dict[str, float]
    cost: float
    visibility: float
    query: str
    action: str
    belief: np.ndarray = field(repr=False)


class InformationGainPolicy(RobotPolicy):
    """Ask the query with the largest expected gain minus cost, or act when none is worth it.

    The last decision of an episode (step T - 2: an answer would arrive when the robot can no
    longer act) never asks. The task states its candidate queries, its answer model
    (`Task.honest_answer_for`) and how it acts on a belief (`Task.decide`).
    """

    def __init__(self, task: Task, source: BeliefSource, query_cost: float = DEFAULT_QUERY_COST,
                 error_rate: float = POPULATION_ERROR_RATE, coarse_rate: float = POPULATION_COARSE_RATE) -> None:
        if not math.isfinite(query_cost) or query_cost < 0:
            raise ValueError(f"query_cost must be a finite number >= 0, got {query_cost}")
        if not task.candidate_queries:
            raise ValueError(f"task {task.name!r} has no candidate queries: it has no information-gain robot")
        self.task = task  # its hooks are class methods: a task instance or a bare one will do
        self.source, self.cost, self.T = source, float(query_cost), int(task.T)
        self.classes = list(task.label_classes)
        self.models: dict[str, tuple[np.ndarray, int]] = {}
        for q in task.candidate_queries:
            options, lik = answer_model(task.vocab, q, [task.honest_answer_for(c, q) for c in self.classes],
                                        error_rate, coarse_rate)
            blind = CANNOT_SEE if CANNOT_SEE in options else NOTHING
            self.models[q] = (lik, options.index(blind))
        self.decisions: list[Decision] = []
        self.reset()

    def reset(self) -> None:
        self.committed = False
        self.last_decision: Decision | None = None

    def gains(self, reading: Reading) -> dict[str, float]:
        """IG of every candidate query under `reading`."""
        return {q: expected_gain(reading.belief, lik, reading.visibility, blind)
                for q, (lik, blind) in self.models.items()}

    def act(self, step: Step) -> tuple[str, str]:  # type: ignore[override]
        """The action and query after `step`. Reads the whole `Step` (the belief source reads its
        truth or the human's pose), not only the message that `RobotPolicy.act` is given."""
        if self.committed:
            self.last_decision = None
            return "idle", NONE
        reading = self.source.read(step)
        gains = self.gains(reading)
        best = max(gains, key=lambda q: gains[q] - self.cost)
        last = step.t >= self.T - 2
        query = best if not last and gains[best] - self.cost > 0 else NONE
        action = self.task.decide(self.classes, np.asarray(reading.belief, np.float64),
                                        asking=query != NONE, last=last)
        self.committed = action.startswith(self.task.commit_prefix)
        self.last_decision = Decision(step.t, gains, self.cost, reading.visibility, query, action, reading.belief)
        return action, query


def make_information_gain_policy(task: Task, source: BeliefSource, **params: float) -> InformationGainPolicy:
    """The information-gain policy of `task` with its options (query_cost, error_rate, coarse_rate)."""
    unknown = sorted(set(params) - {"query_cost", "error_rate", "coarse_rate"})
    if unknown:
        raise ValueError(f"unknown information_gain policy parameter(s): {unknown}")
    return InformationGainPolicy(task, source, **params)


def session_policy(task: Task, options: dict[str, Any], lives: dict[str, LiveBelief] | None = None,
                   world_clf: Classifier | None = None, ego_clf: Classifier | None = None) -> RobotPolicy:
    """The robot policy of a session from its protocol options (`policy`, `belief`, `query_cost`,
    `order`); a method belief reads that method's LiveBelief in `lives` with both classifiers."""
    opts = dict(options)
    policy = opts.pop("policy", "scripted")
    if policy == "scripted":
        return make_policy(task, **opts)
    if policy != "information_gain":
        raise ValueError(f"unknown robot policy {policy!r}; use one of {list(POLICIES)}")
    belief = opts.pop("belief", BELIEF_BAYES)
    if belief == BELIEF_BAYES:
        source: BeliefSource = BayesSource()
    else:
        if lives is None or belief not in lives or world_clf is None or ego_clf is None:
            raise ValueError(f"belief {belief!r} needs that method's live belief and the world and ego classifiers")
        source = ModelSource(lives[belief], world_clf, ego_clf, len(task.label_classes))
    return make_information_gain_policy(task, source, **opts)


def needs_ego(options: dict[str, Any]) -> bool:
    """Whether a policy's options read a method's belief (and so need the ego classifier)."""
    return options.get("policy") == "information_gain" and options.get("belief", BELIEF_BAYES) != BELIEF_BAYES


# ---- the episode measures --------------------------------------------------------------------
def episode_measures(task: Task | type[Task], exchanges: list[tuple[str | None, str | None, str]],
                     final_state: dict) -> dict[str, float]:
    """Per-episode measures of the robot's behaviour in `task` from (query, action, answer received)
    per step (reset step first, its query and action None) and the final task state.

    queries_asked: steps with a query; useless_queries: of those, answered "nothing" or
    "cannot_see"; steps_to_act: the step at which the robot first took its committing action
    (`Task.commit_prefix`: Fetch-Tool a fetch, Table-Assembly push_down), T when it never did;
    correct_action: 1 when the committed action was right (`Task.action_correct`: the fetched
    tool is the one on the screen; the pushed table is assembled), 0 otherwise, also when it
    never acted.
    """
    asked = [(q, a) for q, _, a in exchanges if q not in (None, NONE)]
    acts = [t for t, (_, action, _) in enumerate(exchanges) if action is not None and action.startswith(task.commit_prefix)]
    correct = bool(acts) and task.action_correct(final_state)
    return {"queries_asked": float(len(asked)),
            "useless_queries": float(sum(a in (NOTHING, CANNOT_SEE) for _, a in asked)),
            "steps_to_act": float(acts[0] if acts else task.T),
            "correct_action": float(bool(correct))}
