"""Fetch-Tool: a monitor shows the human which of six tools to fetch; its back hides it from the robot.

Tools: cabinet and table in brown and white, a red and a blue machine. The robot learns the tool
only through the dialogue (or by sitting in the human's seat, which data collection sometimes
does so that the perspective-taking model sees the screen from there).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator

import numpy as np

from leapt.presets import TrainPreset
from study.tasks import scene
from study.tasks.base import (
    CollectionPlan,
    EvaluationFigures,
    Step,
    Task,
    TestPlan,
    Truth,
    normalise,
)
from study.tasks.fetch_tool_policy import FetchToolPolicy
from study.tasks.fetch_tool_vocab import (
    TOOLS,
    consistent_tools,
    tool_colour,
    tool_type,
    vocabulary,
)

#: the evaluation's robot: silent, then colour, then type, then it fetches what the answers pinned
TEST_SCRIPT = (("idle", "none"), ("idle", "colour"), ("idle", "type"))
RGBA = {"brown": "0.5 0.3 0.12 1", "white": "0.96 0.96 0.96 1", "red": "0.9 0.12 0.1 1", "blue": "0.15 0.3 0.95 1"}

SEATS = {  # eye, look-at target
    "near": (np.array([0.0, -0.55, 1.05]), np.array([0.0, 0.05, 0.98])),
    "far": (np.array([0.0, 0.85, 1.25]), np.array([0.0, -0.2, 0.85])),
}
SCREEN_Y, SCREEN_Z = 0.05, 1.0
ICON_POS = np.array([0.0, SCREEN_Y - 0.016, SCREEN_Z])
SHELF = {tool: np.array([0.95, -0.5 + 0.2 * i, 0.0]) for i, tool in enumerate(TOOLS)}
DELIVERY = np.array([0.35, 0.18, 0.74])


def _icon_xml(tool: str) -> str:
    rgba, kind, y = RGBA[tool_colour(tool)], tool_type(tool), 0.0
    dark = "0.1 0.1 0.1 1"
    if kind == "cabinet":
        geoms = [scene.box_geom(f"icon_{tool}_body", f"0 {y} 0", "0.055 0.003 0.095", rgba),
                 scene.box_geom(f"icon_{tool}_door", f"0 {y - 0.004} 0", "0.003 0.002 0.085", dark)]
    elif kind == "table":
        geoms = [scene.box_geom(f"icon_{tool}_top", f"0 {y} 0.045", "0.11 0.003 0.018", rgba),
                 scene.box_geom(f"icon_{tool}_leg1", f"-0.08 {y} -0.025", "0.014 0.003 0.055", rgba),
                 scene.box_geom(f"icon_{tool}_leg2", f"0.08 {y} -0.025", "0.014 0.003 0.055", rgba)]
    else:
        geoms = [f'<geom name="icon_{tool}_wheel" type="cylinder" euler="90 0 0" pos="0 {y} 0" size="0.08 0.003" '
                 f'rgba="{rgba}" group="1" contype="0" conaffinity="0"/>',
                 scene.box_geom(f"icon_{tool}_hub", f"0 {y - 0.004} 0", "0.025 0.002 0.025", dark)]
    return f'<body name="icon_{tool}" mocap="true" pos="0 0 -20">{"".join(geoms)}</body>'


def _prop_xml(tool: str) -> str:
    rgba, kind = RGBA[tool_colour(tool)], tool_type(tool)
    if kind == "cabinet":
        geoms = scene.box_geom(f"prop_{tool}", "0 0 0.09", "0.05 0.05 0.09", rgba)
    elif kind == "table":
        geoms = (scene.box_geom(f"prop_{tool}_top", "0 0 0.1", "0.08 0.06 0.012", rgba)
                 + scene.box_geom(f"prop_{tool}_leg", "0 0 0.045", "0.012 0.012 0.045", rgba))
    else:
        geoms = (f'<geom name="prop_{tool}" type="cylinder" pos="0 0 0.05" size="0.06 0.05" rgba="{rgba}" '
                 'group="1" contype="0" conaffinity="0"/>')
    return f'<body name="prop_{tool}" mocap="true" pos="0 0 -20">{geoms}</body>'


class FetchTool(Task):
    """The Fetch-Tool task (T=5)."""

    name = "fetch_tool"
    display_name = "Fetch-Tool"
    seed_key = 0
    colour = (106, 61, 154)
    T = 5
    # paper: 100 episodes x T5, 400 epochs. pilot: data that covers the test (balanced, the session
    # policy mixed in), as many steps as fit 15 minutes for all five models (1,700 steps).
    presets = {
        "paper": TrainPreset("paper", 100, 5, epochs=400, pt_epochs=400, lr=3e-4, ckpt_every=20),
        "pilot": TrainPreset("pilot", 1200, 5, epochs=25, pt_epochs=20, lr=6e-4, ckpt_every=2),
    }
    gap_target = 0.2
    study_task = True
    policy_params = ("order",)
    candidate_queries = ("which", "type", "colour")
    # the far seat is the robot's own seat and the human's in role-swapped episodes
    human_poses = {"near": {"human_seat": "near"}, "far": {"human_seat": "far"}}
    commit_prefix = "fetch:"
    vocab = vocabulary()
    robot_actions = ("idle",) + tuple(f"fetch:{t}" for t in TOOLS) + ("assemble", "switch_seats")
    human_actions = ("idle",)
    label_name = "tool"
    label_classes = TOOLS
    static_hidden_state = True  # the instruction on the screen is fixed for the episode
    # the paper's qualitative figures: at step 1 nothing has been said, at 2 the human has answered
    # the colour, at 3 the type too (TEST_SCRIPT); the sheet shows the first brown-table episode
    evaluation_figures = EvaluationFigures(
        title="Fetch-Tool: PCA of the simulated human's belief latents, by information given",
        levels={1: "nothing", 2: "colour", 3: "colour + type"}, sheet_hidden="brown_table")

    def worldbody_xml(self) -> str:
        desk = "0.55 0.45 0.35 1"
        static = [
            scene.box_geom("desk_top", "0 0 0.72", "0.6 0.3 0.02", desk, group=0),
            scene.box_geom("desk_leg", "0 0 0.35", "0.05 0.05 0.35", desk, group=0),
            scene.box_geom("monitor_stand", f"0 {SCREEN_Y + 0.02} 0.8", "0.03 0.02 0.08", "0.2 0.2 0.2 1", group=0),
            scene.box_geom("monitor", f"0 {SCREEN_Y} {SCREEN_Z}", "0.2 0.012 0.13", "0.25 0.25 0.27 1", group=0),
            scene.box_geom("screen", f"0 {SCREEN_Y - 0.0125} {SCREEN_Z}", "0.18 0.001 0.115", "0.03 0.04 0.06 1", group=0),
            scene.box_geom("bench", "0.95 0 -0.01", "0.15 0.65 0.012", "0.4 0.4 0.42 1", group=0),
            scene.box_geom("back_wall", "0 -1.6 1.2", "2.5 0.02 1.2", "0.82 0.84 0.88 1", group=0),
            scene.box_geom("front_wall", "0 2.0 1.2", "2.5 0.02 1.2", "0.86 0.82 0.78 1", group=0),
        ]
        static.append(scene.fixed_camera("world", np.array([0.12, -0.62, 1.2]), np.array([0.05, 0.05, 0.95]), 45))
        bodies = [_icon_xml(t) for t in TOOLS] + [_prop_xml(t) for t in TOOLS]
        return "\n".join(static + bodies + [scene.agent_xml("robot", 50), scene.agent_xml("human", 50)])

    # ---- state ----------------------------------------------------------------------------
    def reset_state(self, rng: np.random.Generator, instruction: int | None = None,
                    swap_roles: bool = False, jitter: float = 0.0, human_seat: str | None = None) -> None:
        """`human_seat` ("near" or "far", a study condition) puts the human in that seat whatever
        the robot's; "far" is the robot's seat behind the monitor, where the screen is hidden."""
        self.instruction = int(rng.integers(len(TOOLS))) if instruction is None else int(instruction)
        self.seats = {"robot": "near", "human": "far"} if swap_roles else {"robot": "far", "human": "near"}
        if human_seat is not None:
            if human_seat not in SEATS:
                raise ValueError(f"unknown human_seat {human_seat!r}; use one of {list(SEATS)}")
            self.seats["human"] = human_seat
        self.jitter = float(jitter)
        self.fetched: str | None = None
        self.assembled = False
        self.answers: list[str] = []
        self.robot_mask = np.ones(len(TOOLS), dtype=bool)
        self.robot_seen = False
        self.human_seen = False
        for tool in TOOLS:
            self.set_mocap(f"icon_{tool}", ICON_POS if tool == TOOLS[self.instruction] else scene.PARKED)
            self.set_mocap(f"prop_{tool}", SHELF[tool])
        self._place_agents()

    def _place_agents(self) -> None:
        for agent, seat in self.seats.items():
            eye, target = SEATS[seat]
            if self.jitter:
                eye = eye + self.rng.uniform(-self.jitter, self.jitter, 3) * np.array([1.0, 0.5, 0.6])
            self.place_agent(agent, eye, target)

    def visible_target(self) -> tuple[str, ...]:
        return self._icon_geoms[self.instruction]

    @functools.cached_property
    def _icon_geoms(self) -> list[tuple[str, ...]]:
        """Names of each tool's screen-icon geoms (looked up once, used at every step)."""
        out = []
        for tool in TOOLS:
            body = self.model.body(f"icon_{tool}").id
            out.append(tuple(self.model.geom(i).name for i in range(self.model.ngeom) if self.model.geom_bodyid[i] == body))
        return out

    # ---- dialogue -------------------------------------------------------------------------
    def honest_answer(self, query: str) -> str:
        if query == "none" or not self.human_seen:
            return "nothing"
        return self.honest_answer_for(TOOLS[self.instruction], query)

    def receive_answer(self, query: str, answer: str) -> None:
        if answer == "nothing":
            return
        self.answers.append(answer)
        mask = self.robot_mask & consistent_tools(answer)
        # A participant may contradict themselves; the robot then trusts the latest answer.
        self.robot_mask = mask if mask.any() else consistent_tools(answer)

    # ---- world ----------------------------------------------------------------------------
    def act(self, robot_action: str) -> None:
        if robot_action.startswith("fetch:"):
            tool = robot_action.split(":", 1)[1]
            if self.fetched:
                self.set_mocap(f"prop_{self.fetched}", SHELF[self.fetched])
            self.fetched = tool
            self.set_mocap(f"prop_{tool}", DELIVERY)
        elif robot_action == "assemble":
            self.assembled = self.fetched == TOOLS[self.instruction]
        elif robot_action == "switch_seats":
            self.seats = {"robot": self.seats["human"], "human": self.seats["robot"]}
        self._place_agents()

    def observe(self, visible: dict[str, bool]) -> None:
        self.robot_seen |= visible["robot"]
        self.human_seen |= visible["human"]

    def _belief(self, seen: bool, mask: np.ndarray) -> np.ndarray:
        if seen:
            return np.eye(len(TOOLS))[self.instruction]
        return normalise(mask.astype(float))

    def truth(self, visible: dict[str, bool]) -> Truth:
        return Truth(
            state={"instruction": TOOLS[self.instruction], "seats": dict(self.seats), "fetched": self.fetched,
                   "assembled": self.assembled, "answers": list(self.answers)},
            visible=dict(visible),
            classes=list(TOOLS),
            label=self.instruction,
            robot_belief=self._belief(self.robot_seen, self.robot_mask),
            # The human hears only queries: what they know is what their seat has shown them.
            human_belief=self._belief(self.human_seen, np.ones(len(TOOLS), dtype=bool)),
        )

    # ---- data collection ------------------------------------------------------------------
    def collection_options(self, rng: np.random.Generator) -> dict:
        return {"swap_roles": bool(rng.random() < 0.2), "jitter": 0.05}

    def collection_answer(self, rng: np.random.Generator, query: str) -> str:
        """What the collected human says: honest, sometimes coarser (15 %) or nothing (5 %)."""
        honest = self.honest_answer(query)
        if query == "none" or honest == "nothing":
            return honest
        u = rng.random()
        if u < 0.05:
            return "nothing"
        coarser = self.vocab.coarser.get(honest, ())
        if coarser and u < 0.20:
            return str(coarser[int(rng.integers(len(coarser)))])
        return honest

    def collection_plan(self, rng: np.random.Generator, index: int) -> CollectionPlan:
        """Tool by episode index (balanced); roles swapped in 20 % so the robot sees the screen
        from the human's seat; half the episodes run the session policy (both question orders,
        sometimes after a silent first step as in the evaluation, 10 % random actions), half are
        random actions with queries at 75 % of steps."""
        options = {"instruction": index % len(TOOLS), "swap_roles": bool(rng.random() < 0.2),
                   "jitter": float(rng.choice([0.0, 0.05]))}
        if rng.random() < 0.5:
            def act_random(step: Step) -> tuple[str, str, str]:
                action, _ = self.random_action(rng)
                query = self.vocab.queries[1 + rng.integers(3)] if rng.random() < 0.75 else "none"
                return action, query, self.collection_answer(rng, query)

            return CollectionPlan("random", options, act_random)
        order = ("colour", "type") if rng.random() < 0.5 else ("type", "colour")
        policy = FetchToolPolicy(TOOLS, order=order)
        silent_first = rng.random() < 0.5

        def act_session(step: Step) -> tuple[str, str, str]:
            if silent_first and step.t == 0:
                action, query = "idle", "none"
            else:
                action, query = policy.act(step)
                if rng.random() < 0.1:
                    action = self.random_action(rng)[0]
                if query == "none" and rng.random() < 0.3:
                    query = self.vocab.queries[1 + rng.integers(3)]
            return action, query, self.collection_answer(rng, query)

        return CollectionPlan("session", options, act_session)

    def random_action(self, rng: np.random.Generator) -> tuple[str, str]:
        u = rng.random()
        if u < 0.45:
            action = "idle"
        elif u < 0.88:
            action = f"fetch:{TOOLS[rng.integers(len(TOOLS))]}"
        elif u < 0.97:
            action = "assemble"
        else:
            action = "switch_seats"
        query = self.vocab.queries[1 + rng.integers(3)] if rng.random() < 0.6 else "none"
        return action, query

    # ---- study and evaluation --------------------------------------------------------------
    @classmethod
    def session_policy(cls, order: tuple[str, ...] | list[str] = ("colour", "type"), **params) -> FetchToolPolicy:
        """Ask colour or type (in ``order``) until the answers pin one tool, then fetch it."""
        if params:
            raise ValueError(f"unknown fetch_tool policy parameter(s): {sorted(params)}")
        tools = [a.split(":", 1)[1] for a in cls.robot_actions if a.startswith("fetch:")]
        return FetchToolPolicy(tools, order=tuple(order))

    @classmethod
    def policy_param_problem(cls, key: str, value: object) -> tuple[str, str] | None:
        """`order`: the scripted robot's question order, distinct queries from colour, type, which."""
        queries = ("colour", "type", "which")
        ok = isinstance(value, list) and value and all(isinstance(q, str) for q in value)
        if not ok or len(set(value)) != len(value) or any(q not in queries for q in value):
            return f"must be a list of distinct queries from {list(queries)}, got {value!r}", 'use e.g. order = ["colour", "type"]'
        return None

    @classmethod
    def honest_answer_for(cls, label: str, query: str) -> str:
        return {"which": f"tool:{label}", "type": f"type:{tool_type(label)}", "colour": f"colour:{tool_colour(label)}"}[query]

    @classmethod
    def decide(cls, classes: list[str], belief: np.ndarray, asking: bool, last: bool) -> str:
        """While asking, idle; otherwise fetch the most probable tool (first on ties)."""
        return "idle" if asking else f"fetch:{classes[int(np.argmax(belief))]}"

    @classmethod
    def action_correct(cls, final_state: dict) -> bool:
        return final_state.get("fetched") == final_state.get("instruction")

    @classmethod
    def test_block(cls) -> list[dict]:
        """Every one of the six tools once as the instruction."""
        return [{"instruction": i} for i in range(len(TOOLS))]

    @classmethod
    def test_plan(cls, cell: dict, reset_seed: int) -> TestPlan:
        """The cell's instruction, answered honestly."""
        i = int(cell["instruction"])
        return TestPlan("honest", reset_seed, {"instruction": i}, "instruction", list(range(len(TOOLS))),
                        hidden=TOOLS[i])

    def test_actor(self, plan: TestPlan) -> Callable[[Step], tuple[str, str]]:
        def act(step: Step) -> tuple[str, str]:
            if step.t < len(TEST_SCRIPT):
                return TEST_SCRIPT[step.t]
            b = step.truth.robot_belief
            return (f"fetch:{step.truth.classes[int(np.argmax(b))]}" if b.max() == 1 else "idle"), "none"

        return act

    def preview_episode(self, seed: int) -> Iterator[Step]:
        step = self.reset(seed, instruction=2)  # brown table
        yield step
        for action, query in (*TEST_SCRIPT, ("fetch:brown_table", "none")):
            step = self.step(action, query)
            yield step

    def labelled_view(self, view: str, k: int, rng: np.random.Generator) -> np.ndarray | None:
        # In "ego", either agent may be the one at the near seat: the PT model learns that view
        # from the robot sitting there, the human camera is what it should predict.
        swap = bool(rng.random() < 0.5)
        step = self.reset(int(rng.integers(2**31)), instruction=k, swap_roles=swap, jitter=float(rng.uniform(0, 0.06)))
        for _ in range(int(rng.integers(3))):
            action, _query = self.random_action(rng)
            if view == "ego" and action == "switch_seats":
                action = "idle"
            step = self.step(action, "none")
        assert step.truth.label == k and step.truth.classes[k] == TOOLS[k]
        if view == "world":
            return step.images["world"]
        agent = next(a for a, seat in self.seats.items() if seat == "near")
        return step.images[agent] if step.truth.visible[agent] else None
