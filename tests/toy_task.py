"""A fourth task that exists only for the tests: one module and one registry line.

Toy-Ball: a ball, red or blue, lies on a table. A screen stands between the ball and the robot,
so the robot never sees it; the human sees it from the front seat and not from the back seat,
beside the robot. The robot asks "what colour is the ball?" and picks the ball it believes in.

Everything the project asks of a task is declared here; `tests/test_toy_task.py` registers it
with one line (``REGISTRY["toy_ball"] = "toy_task:ToyBall"``) and runs a study session and an
evaluation on it without touching any other module.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from leapt.presets import TrainPreset
from study.tasks import scene
from study.tasks.base import Step, Task, TestPlan, Truth, normalise
from study.tasks.robot import CANNOT_SEE, NONE, HasMessage, RobotPolicy
from study.tasks.vocab import Vocab

COLOURS = ("red", "blue")
RGBA = {"red": "0.85 0.15 0.12 1", "blue": "0.15 0.3 0.85 1"}
TABLE_TOP = 0.7
SEATS = {  # eye, target
    "robot": (np.array([0.0, 0.9, 1.0]), np.array([0.0, 0.0, 0.75])),
    "front": (np.array([0.0, -0.8, 1.0]), np.array([0.0, 0.0, 0.75])),
    "back": (np.array([0.3, 0.9, 1.0]), np.array([0.0, 0.0, 0.75])),
}

VOCAB = Vocab(
    queries=("none", "colour"),
    answers=("nothing", "cannot_see", "red", "blue"),
    query_text={"none": "(the robot says nothing)", "colour": "What colour is the ball?"},
    answer_label={"nothing": "nothing", "cannot_see": "I cannot see it", "red": "red", "blue": "blue"},
    keys={"nothing": "n", "cannot_see": "x", "red": "r", "blue": "b"},
    options={"none": ("nothing",), "colour": ("red", "blue", "cannot_see")},
)


class AskThenPick(RobotPolicy):
    """Ask the colour until the answer names one, then pick that ball and idle."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.picked = False

    def act(self, step: HasMessage) -> tuple[str, str]:
        if self.picked:
            return "idle", NONE
        if step.message in COLOURS:
            self.picked = True
            return f"pick:{step.message}", NONE
        return "idle", "colour"


class ToyBall(Task):
    """Toy-Ball (T=3), a study task."""

    name = "toy_ball"
    display_name = "Toy-Ball"
    seed_key = 3  # the position it was registered at before seeds had keys: its numbers stay the same
    colour = (140, 86, 75)
    T = 3
    presets = {p: TrainPreset(p, 8, 3, epochs=1, pt_epochs=1, ckpt_every=1) for p in ("pilot", "paper")}
    gap_target = 0.5
    study_task = True
    candidate_queries = ("colour",)
    human_poses = {"front": {"human_seat": "front"}, "back": {"human_seat": "back"}}
    commit_prefix = "pick:"
    vocab = VOCAB
    robot_actions = ("idle", "pick:red", "pick:blue")
    human_actions = ("idle",)
    label_name = "ball_colour"
    label_classes = COLOURS
    static_hidden_state = True
    # tiny classifiers that still pass the instrument's 99 % (two colours, one seat each way)
    classifier_settings = {"n_train_per_class": 16, "n_test_per_class": 8, "epochs": 10, "batch": 8}

    def worldbody_xml(self) -> str:
        parts = [
            scene.box_geom("table", f"0 0 {TABLE_TOP / 2}", f"0.4 0.3 {TABLE_TOP / 2}", "0.55 0.45 0.35 1", group=0),
            scene.box_geom("screen", "0 0.3 0.95", "0.4 0.01 0.25", "0.3 0.3 0.32 1", group=scene.GROUP_OCCLUDER),
            scene.fixed_camera("world", np.array([0.0, -0.3, 1.6]), np.array([0.0, 0.0, 0.75]), 50),
            scene.agent_xml("robot", 50), scene.agent_xml("human", 50),
        ]
        for c in COLOURS:
            parts.append(f'<body name="ball_{c}" mocap="true" pos="0 0 -20"><geom name="ball_{c}_geom" '
                         f'type="sphere" size="0.07" rgba="{RGBA[c]}" group="1" contype="0" conaffinity="0"/></body>')
        return "\n".join(parts)

    # ---- state and dialogue -----------------------------------------------------------------
    def reset_state(self, rng: np.random.Generator, colour: int | None = None, human_seat: str = "front") -> None:
        self.ball = int(rng.integers(2)) if colour is None else int(colour)
        self.human_seat, self.picked = human_seat, None
        self.robot_belief, self.human_belief = np.full(2, 0.5), np.full(2, 0.5)
        for i, c in enumerate(COLOURS):
            self.set_mocap(f"ball_{c}", np.array([0.0, 0.0, TABLE_TOP + 0.07]) if i == self.ball else scene.PARKED)
        self.place_agent("robot", *SEATS["robot"])
        self.place_agent("human", *SEATS[human_seat])

    def visible_target(self) -> tuple[str, ...]:
        return (f"ball_{COLOURS[self.ball]}_geom",)

    def honest_answer(self, query: str) -> str:
        if query == "none":
            return "nothing"
        return COLOURS[self.ball] if self.human_belief.max() == 1 else CANNOT_SEE

    def receive_answer(self, query: str, answer: str) -> None:
        if answer in COLOURS:
            self.robot_belief = np.eye(2)[COLOURS.index(answer)]

    def act(self, robot_action: str) -> None:
        if robot_action.startswith("pick:"):
            self.picked = robot_action.split(":", 1)[1]

    def observe(self, visible: dict[str, bool]) -> None:
        if visible["robot"]:
            self.robot_belief = np.eye(2)[self.ball]
        if visible["human"]:
            self.human_belief = np.eye(2)[self.ball]

    def truth(self, visible: dict[str, bool]) -> Truth:
        return Truth(state={"ball": COLOURS[self.ball], "picked": self.picked, "human_seat": self.human_seat},
                     visible=dict(visible), classes=list(COLOURS), label=self.ball,
                     robot_belief=normalise(self.robot_belief), human_belief=normalise(self.human_belief))

    def random_action(self, rng: np.random.Generator) -> tuple[str, str]:
        return self.robot_actions[int(rng.integers(3))], ("colour" if rng.random() < 0.6 else "none")

    def collection_options(self, rng: np.random.Generator) -> dict:
        return {"human_seat": ("front", "back")[int(rng.integers(2))]}

    # ---- the study ----------------------------------------------------------------------------
    @classmethod
    def session_policy(cls, **params) -> RobotPolicy:
        if params:
            raise ValueError(f"unknown toy_ball policy parameter(s): {sorted(params)}")
        return AskThenPick()

    @classmethod
    def honest_answer_for(cls, label: str, query: str) -> str:
        return label

    @classmethod
    def decide(cls, classes: list[str], belief: np.ndarray, asking: bool, last: bool) -> str:
        return "idle" if asking else f"pick:{classes[int(np.argmax(belief))]}"

    @classmethod
    def action_correct(cls, final_state: dict) -> bool:
        return final_state.get("picked") == final_state.get("ball")

    # ---- the evaluation -----------------------------------------------------------------------
    @classmethod
    def test_block(cls) -> list[dict]:
        return [{"colour": 0}, {"colour": 1}]

    @classmethod
    def test_plan(cls, cell: dict, reset_seed: int) -> TestPlan:
        return TestPlan("honest", reset_seed, {"colour": cell["colour"]}, "colour", [0, 1],
                        hidden=f"colour {cell['colour']}")

    def test_actor(self, plan: TestPlan) -> Callable[[Step], tuple[str, str]]:
        policy = self.session_policy()
        return policy.act

    def preview_episode(self, seed: int) -> Iterator[Step]:
        step = self.reset(seed, colour=0)
        yield step
        policy = self.session_policy()
        while not step.done:
            step = self.step(*policy.act(step))
            yield step

    def labelled_view(self, view: str, k: int, rng: np.random.Generator) -> np.ndarray | None:
        step: Step = self.reset(int(rng.integers(2**31)), colour=k)
        return step.images["world"] if view == "world" else step.images["human"]
