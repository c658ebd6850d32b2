"""False-Belief (Sally-Anne): two boxes open towards the front, a drill in one of them.

The human looks inside at the first step and walks away; the robot, which stands behind the
boxes and never sees inside, swaps them (or not) while the human is away. The human's belief is
where they last saw the drill.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from leapt.presets import TrainPreset
from study.tasks import scene
from study.tasks.base import CollectionPlan, Step, Task, TestPlan, Truth, normalise
from study.tasks.vocab import Vocab

SIDES = ("left", "right")
SIDE_X = (-0.22, 0.22)
BOX_COLOURS = {"red": "0.85 0.15 0.12 1", "green": "0.15 0.65 0.25 1"}
TABLE_TOP = 0.7
POSES = {  # eye, target
    "front": (np.array([0.0, -0.75, 1.0]), np.array([0.0, 0.0, 0.78])),
    "behind": (np.array([0.0, 0.8, 1.15]), np.array([0.0, 0.0, 0.78])),
    "away": (np.array([2.2, -1.0, 1.5]), np.array([3.2, -1.6, 1.4])),
}
POSES_ORDER = tuple(POSES)
FRONT_BOX_AT = 1  # the human's default schedule: at the front for the first step only


def _vocab() -> Vocab:
    return Vocab(
        queries=("none",),
        answers=("nothing", "cannot_see"),
        query_text={"none": "(the robot says nothing)"},
        answer_label={"nothing": "nothing", "cannot_see": "I cannot see"},
        keys={"nothing": "n", "cannot_see": "x"},
        options={"none": ("nothing",)},
    )


def _box_xml(colour: str) -> str:
    rgba = BOX_COLOURS[colour]
    walls = [  # open front (-y): bottom, back, two sides, lid
        scene.box_geom(f"{colour}_bottom", "0 0 0.005", "0.12 0.1 0.005", rgba),
        scene.box_geom(f"{colour}_back", "0 0.095 0.09", "0.12 0.005 0.09", rgba),
        scene.box_geom(f"{colour}_left", "-0.115 0 0.09", "0.005 0.1 0.09", rgba),
        scene.box_geom(f"{colour}_right", "0.115 0 0.09", "0.005 0.1 0.09", rgba),
        scene.box_geom(f"{colour}_lid", "0 0 0.18", "0.12 0.1 0.005", rgba),
    ]
    return f'<body name="box_{colour}" mocap="true" pos="0 0 -20">{"".join(walls)}</body>'


class FalseBelief(Task):
    """The False-Belief test (T=5)."""

    name = "false_belief"
    display_name = "False-Belief"
    seed_key = 2
    colour = (227, 26, 28)
    T = 5
    # paper: 30 episodes x T5, 100 epochs; pilot: 2,760 steps for the world models (at 1,380 the
    # transition at the robot's swap kept ~7 % of the particles off their box, so their human
    # streams were scored against another world: per-stream accuracy 0.93 switched; docs/RESULTS.md)
    presets = {
        "paper": TrainPreset("paper", 30, 5, epochs=100, pt_epochs=100, lr=3e-4, ckpt_every=10),
        "pilot": TrainPreset("pilot", 400, 5, epochs=120, pt_epochs=60, lr=6e-4, ckpt_every=5),
    }
    # The robot's own swap moves the hidden state and a particle must follow it, so the h prior
    # keeps h_{t-1} (with dropout).
    model_settings = {"prior_prev_h": True, "h_prev_dropout": 0.5}
    gap_target = 0.2
    vocab = _vocab()
    robot_actions = ("idle", "swap_boxes", "move_front", "move_behind")
    human_actions = ("idle",)
    label_name = "drill_side"
    label_classes = SIDES

    def worldbody_xml(self) -> str:
        static = [
            scene.box_geom("table", f"0 0 {TABLE_TOP / 2}", f"0.5 0.3 {TABLE_TOP / 2}", "0.55 0.45 0.35 1", group=0),
            scene.box_geom("wall", "0 2.0 1.2", "3 0.02 1.2", "0.86 0.82 0.78 1", group=0),
            scene.box_geom("wall_far", "4.0 -2.0 1.2", "0.02 3 1.2", "0.8 0.83 0.9 1", group=0),
            scene.box_geom("wall_front", "0 -2.6 1.2", "4 0.02 1.2", "0.82 0.84 0.88 1", group=0),
            scene.fixed_camera("world", np.array([0.0, -0.72, 1.0]), np.array([0.0, 0.0, 0.78]), 55),
        ]
        drill = f"""<body name="drill" mocap="true" pos="0 0 -20">
              {scene.box_geom("drill_body", "0 0 0.07", "0.05 0.02 0.025", "0.15 0.15 0.18 1")}
              {scene.box_geom("drill_grip", "0.02 0 0.03", "0.012 0.015 0.03", "0.95 0.75 0.1 1")}
              {scene.box_geom("drill_bit", "-0.075 0 0.07", "0.025 0.004 0.004", "0.7 0.7 0.72 1")}
              {scene.box_geom("drill_marker", "0 0.01 0.27", "0.09 0.06 0.03", "0.98 0.8 0.05 1",
                              group=scene.GROUP_WORLD_MARKER)}
            </body>"""
        bodies = [_box_xml(c) for c in BOX_COLOURS] + [drill]
        return "\n".join(static + bodies + [scene.agent_xml("robot", 50), scene.agent_xml("human", 50)])

    # ---- state ----------------------------------------------------------------------------
    def reset_state(self, rng: np.random.Generator, drill_box: str | None = None, red_side: int | None = None,
                    robot_pose: str = "behind", human_schedule: tuple[str, ...] | None = None,
                    robot_schedule: tuple[str, ...] | None = None) -> None:
        """Only the robot swaps the boxes (action `swap_boxes`), in training and at test alike.

        `human_schedule` / `robot_schedule`: each agent's pose per step (the robot's schedule lets
        training data walk the robot away as the human does at test; its own moves override it)."""
        colours = tuple(BOX_COLOURS)
        self.drill_box = drill_box or colours[int(rng.integers(2))]
        red = int(rng.integers(2)) if red_side is None else int(red_side)
        self.box_side = {"red": red, "green": 1 - red}
        self.robot_schedule = robot_schedule
        self.robot_pose = robot_schedule[0] if robot_schedule else robot_pose
        self.human_schedule = human_schedule or tuple(
            "front" if t < FRONT_BOX_AT else "away" for t in range(self.T))
        self.human_pose = self.human_schedule[0]
        self.swaps = 0
        # Each agent tracks a belief over which box holds the drill plus the box order it saw.
        self.robot_box = np.array([0.5, 0.5])  # P(drill in red), P(drill in green)
        self.human_box = np.array([0.5, 0.5])
        self._place()

    def _place(self) -> None:
        for colour, side in self.box_side.items():
            self.set_mocap(f"box_{colour}", np.array([SIDE_X[side], 0.0, TABLE_TOP]))
        self.set_mocap("drill", np.array([SIDE_X[self.box_side[self.drill_box]], -0.01, TABLE_TOP]))
        for agent, pose in (("robot", self.robot_pose), ("human", self.human_pose)):
            eye, target = POSES[pose]
            self.place_agent(agent, eye, target)

    @property
    def drill_side(self) -> int:
        return self.box_side[self.drill_box]

    def visible_target(self) -> tuple[str, ...]:
        return ("drill_body", "drill_grip", "drill_bit")

    # ---- dialogue -------------------------------------------------------------------------
    def honest_answer(self, query: str) -> str:
        return "nothing"

    def receive_answer(self, query: str, answer: str) -> None:
        return None  # the False-Belief test has no dialogue

    # ---- world ----------------------------------------------------------------------------
    def act(self, robot_action: str) -> None:
        if robot_action == "swap_boxes":
            self.box_side = {c: 1 - s for c, s in self.box_side.items()}
            self.swaps += 1
        if robot_action in ("move_front", "move_behind"):
            self.robot_pose = "front" if robot_action == "move_front" else "behind"
        elif self.robot_schedule:
            self.robot_pose = self.robot_schedule[min(self.t, self.T - 1)]
        self.human_pose = self.human_schedule[min(self.t, self.T - 1)]
        self._place()

    def observe(self, visible: dict[str, bool]) -> None:
        # Box colours make the order visible to anyone not away; the drill only from the front.
        drill_in = np.array([self.drill_box == "red", self.drill_box == "green"], dtype=float)
        if visible["robot"]:
            self.robot_box = drill_in
        if visible["human"]:
            self.human_box = drill_in

    def _side_belief(self, box_belief: np.ndarray, order: dict[str, int]) -> np.ndarray:
        side = np.zeros(2)
        side[order["red"]] += box_belief[0]
        side[order["green"]] += box_belief[1]
        return normalise(side)

    def truth(self, visible: dict[str, bool]) -> Truth:
        # The robot always sees the box order; the human saw it last when they were not away.
        if self.human_pose != "away" or not hasattr(self, "human_order"):
            self.human_order = dict(self.box_side)
        return Truth(
            state={"drill_box": self.drill_box, "box_side": dict(self.box_side), "swaps": self.swaps,
                   "robot_pose": self.robot_pose, "human_pose": self.human_pose,
                   "human_last_order": dict(self.human_order)},
            visible=dict(visible),
            classes=list(SIDES),
            label=self.drill_side,
            robot_belief=self._side_belief(self.robot_box, self.box_side),
            human_belief=self._side_belief(self.human_box, self.human_order),
        )

    # ---- data collection ------------------------------------------------------------------
    def collection_options(self, rng: np.random.Generator) -> dict:
        return {"robot_pose": ("front", "behind")[int(rng.integers(2))]}

    def random_action(self, rng: np.random.Generator) -> tuple[str, str]:
        return self.robot_actions[int(rng.integers(len(self.robot_actions)))], "none"

    def human_stream_inputs(self, step: Step, dialogue: bool | None = None) -> dict[str, np.ndarray]:
        """Away from the boxes the human does not see what the robot does: its action is idle."""
        out = super().human_stream_inputs(step, dialogue)
        if step.truth.state["human_pose"] == "away":
            out["prev_action"] = np.eye(len(self.robot_actions), dtype=np.float32)[0]
        return out

    def collection_plan(self, rng: np.random.Generator, index: int) -> CollectionPlan:
        """Drill box and box order by episode index (balanced). 30 %: the robot plays the human's
        part (front at t = 0, then away, as the human at test; idle); 30 %: the test condition
        (robot behind, the human front then away, the robot swaps the boxes at t = 1 or 2 in half
        of them); 40 %: random start pose (front, behind, away) and random actions."""
        options = {"drill_box": tuple(BOX_COLOURS)[index % 2], "red_side": (index // 2) % 2}
        u = rng.random()
        if u < 0.3:
            schedule = tuple("front" if t < FRONT_BOX_AT else "away" for t in range(self.T))
            options.update(robot_schedule=schedule, human_schedule=tuple(
                POSES_ORDER[int(rng.integers(3))] for _ in range(self.T)))
            return CollectionPlan("as_human", options, lambda step: ("idle", "none", None))
        if u < 0.6:
            swap_at = int(rng.integers(1, 3)) if rng.random() < 0.5 else -1
            options.update(robot_pose="behind")
            return CollectionPlan("test", options,
                                  lambda step: ("swap_boxes" if step.t == swap_at else "idle", "none", None))
        options.update(robot_pose=POSES_ORDER[int(rng.integers(3))])
        return CollectionPlan("random", options, lambda step: (*self.random_action(rng), None))

    # ---- evaluation ------------------------------------------------------------------------
    belief_accuracy_measured = True  # the paper's false-belief measure: is each stream's belief right?

    @classmethod
    def test_block(cls) -> list[dict]:
        """Both drill boxes on both sides, switched and not switched: 8 cells."""
        return [{"drill_box": box, "red_side": side, "switched": switched}
                for switched in (False, True) for box in ("red", "green") for side in (0, 1)]

    @classmethod
    def test_plan(cls, cell: dict, reset_seed: int) -> TestPlan:
        """The cell's drill box and red-box side. Where switched, the robot swaps the boxes with
        its own action, as in training (step 1 -> 2, the human away)."""
        switched, box, side = bool(cell["switched"]), str(cell["drill_box"]), int(cell["red_side"])
        opts = {"drill_box": box, "red_side": side, "robot_pose": "behind"}
        return TestPlan("switched" if switched else "not_switched", reset_seed, opts, "drill_box", ["red", "green"],
                        swap_at=1 if switched else None,
                        hidden=f"drill in {box}, red box at side {side}")

    def test_actor(self, plan: TestPlan) -> Callable[[Step], tuple[str, str]]:
        return lambda step: (("swap_boxes" if plan.swap_at == step.t else "idle"), "none")

    def preview_episode(self, seed: int) -> Iterator[Step]:
        step = self.reset(seed, drill_box="red", red_side=0)
        yield step
        for t in range(self.T - 1):
            step = self.step("swap_boxes" if t == 1 else "idle")  # swapped while the human is away
            yield step

    def labelled_view(self, view: str, k: int, rng: np.random.Generator) -> np.ndarray | None:
        drill_box = ("red", "green")[int(rng.integers(2))]
        red_side = k if drill_box == "red" else 1 - k
        robot_pose = ("front", "behind")[int(rng.integers(2))]
        if view == "ego":
            human = "front"
        else:
            human = ("front", "behind", "away")[int(rng.integers(3))]
        step = self.reset(int(rng.integers(2**31)), drill_box=drill_box, red_side=red_side, robot_pose=robot_pose,
                          human_schedule=(human,) * self.T)
        assert step.truth.label == k
        if view == "world":
            return step.images["world"]
        return step.images["human"] if step.truth.visible["human"] else None
