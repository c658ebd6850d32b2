"""Table-Assembly: the robot holds a tabletop with a peg beneath; a socket (the hole) sits on a base.

The tabletop hides peg and hole from a high viewpoint; a low viewpoint sees under the table.
The robot knows where it holds the table (table_x); the hole position is hidden from it.
d = hole_x - table_x; the dialogue answers give d's direction and a magnitude bin.
"""

from __future__ import annotations

import numpy as np

from leapt.presets import TrainPreset
from leapt.spec import ModalitySpec
from study.tasks import scene
from study.tasks.base import CollectionPlan, Step, Task, TestPlan, Truth, normalise
from study.tasks.table_assembly_policy import TableAssemblyPolicy
from study.tasks.table_assembly_scene import (
    AGENT_X_RANGE,
    AGENT_Y,
    AGENT_Z_RANGE,
    BASE_TOP,
    BIN_CLASSES,
    EGO_FOVY,
    GRID,
    HOLE_VALUES,
    MARKER_Z,
    MOVE,
    SEATED_Z,
    SOCKET,
    TABLE_LIMIT,
    TABLE_Z,
    d_bin,
    marker_x,
    table_pairs,
    vocabulary,
)


class TableAssembly(Task):
    """The Table-Assembly task (T=10)."""

    name = "table_assembly"
    display_name = "Table-Assembly"
    seed_key = 1
    colour = (51, 160, 44)
    T = 10
    # paper: 300 episodes x T10, 700 epochs. pilot: the world models 26 epochs at 8 episodes a
    # batch (3,510 steps). Measured on LEAPT-GRU's belief-PT gap (12 test episodes, seed 0): 13
    # epochs at 16 a batch 1.12, at 8 a batch 0.77 (the same compute), 26 / 39 epochs at 16 0.56 /
    # 0.50; a cosine rate at 8 a batch 1.16, lr 1.2e-3 left q(h | y) uniform (no codebook).
    # LEAPT-T keeps 16 a batch (1,768 steps): at 8 its robot belief improved and its human streams
    # got worse, belief PT 1.81 against 0.84 on validation episodes (`evaluate --seed 1`, 12 episodes).
    # d_chi keeps 16 a batch and 50 epochs (3,400 steps, ~7 min): at 10 it drew no socket and every
    # low view it rendered read as "aligned" (0.74 of held-out renders right, 0.94 at 50).
    presets = {
        "paper": TrainPreset("paper", 300, 10, epochs=700, pt_epochs=200, lr=3e-4, ckpt_every=20),
        "pilot": TrainPreset("pilot", 1200, 10, epochs=26, pt_epochs=50, batch_size=8, lr=6e-4,
                             method_batch=(("leapt_transformer", 16), ("perspective", 16)), ckpt_every=2),
    }
    # No h_{t-1} in the h prior: q(h | y) barely changes within an episode, so the prior learnt to
    # copy h_{t-1} and, fed its own first sample at test, ignored later answers (probe: 3.79 with,
    # 0.58 without; the table's moves reach the prior through s and a_{t-1}).
    model_settings = {}
    gap_target = 0.5
    study_task = True
    candidate_queries = ("where",)
    # both heights lie in the collected range 0.38..1.35 (1.25 is the robot's height)
    human_poses = {"low": {"human": (0.0, 0.45)}, "high": {"human": (0.0, 1.25)}}
    commit_prefix = "push_down"
    vocab = vocabulary()
    robot_actions = ("idle", "table_left", "table_right", "push_down",
                     "move_left", "move_right", "move_up", "move_down")
    human_actions = ("idle", "move_left", "move_right", "move_up", "move_down")
    label_name = "d_bin"
    label_classes = BIN_CLASSES
    # The human streams read the hole from their own (d_chi-rendered) low view; with their own
    # answers too they were confidently wrong after a table move (belief PT 2.44 / 2.17 for LEAPT-T
    # / LEAPT-GRU, 1.53 / 1.13 without; docs/MODELS.md): no low view has answers in training.
    streams_hear_dialogue = False

    def worldbody_xml(self) -> str:
        wood, base = "0.72 0.55 0.36 1", "0.45 0.45 0.48 1"
        static = [
            scene.box_geom("base", f"0 0 {BASE_TOP / 2}", f"0.4 0.2 {BASE_TOP / 2}", base, group=0),
            scene.box_geom("wall", "0 -2.2 1.2", "3 0.02 1.2", "0.82 0.84 0.88 1", group=0),
            scene.box_geom("wall2", "0 2.2 1.2", "3 0.02 1.2", "0.86 0.82 0.78 1", group=0),
            # The task-complete view is a schematic seen from above: a backdrop that fills the
            # frame, the peg as a red bar in the middle (upper half) and the hole as a blue bar
            # (lower half) at marker_x(d), so their offset shows d's answer bin legibly. It does
            # not show where the table is (a view that did, the peg bar at 0.5 x table_x, left
            # LEAPT-T's codebook without a code per bin in 2 of 2 seeds; docs/RESULTS.md).
            # Only the world camera draws these markers.
            scene.box_geom("world_backdrop", f"0 0 {MARKER_Z - 0.1}", "0.6 0.6 0.003", "0.55 0.55 0.58 1",
                           group=scene.GROUP_WORLD_MARKER),
            scene.box_geom("peg_marker", f"0 0.2 {MARKER_Z}", "0.03 0.2 0.003", "0.95 0.15 0.1 1",
                           group=scene.GROUP_WORLD_MARKER),
            scene.fixed_camera("world", np.array([0.0, -0.001, 1.45]), np.array([0.0, 0.0, 0.3]), 0.9,
                                orthographic=True),
        ]
        hole = f"""<body name="hole" mocap="true" pos="0 0 -20">
              {scene.box_geom("socket", f"0 0 {SOCKET[2]}", " ".join(map(str, SOCKET)), "0.1 0.25 0.95 1")}
              {scene.box_geom("socket_mouth", f"0 0 {2 * SOCKET[2] + 0.001}", "0.025 0.025 0.001", "0.02 0.02 0.05 1")}
            </body>
            <body name="hole_marker" mocap="true" pos="0 0 -20">
              {scene.box_geom("hole_marker", "0 0 0", "0.03 0.2 0.003", "0.1 0.2 0.85 1",
                              group=scene.GROUP_WORLD_MARKER)}
            </body>"""
        table = f"""<body name="table" mocap="true" pos="0 0 -20">
              {scene.box_geom("tabletop", "0 0 0", "0.45 0.44 0.02", wood, group=scene.GROUP_OCCLUDER)}
              <geom name="peg" type="cylinder" fromto="0 0 -0.02 0 0 -0.24" size="0.03"
                    rgba="0.9 0.15 0.1 1" group="1" contype="0" conaffinity="0"/>
            </body>"""
        return "\n".join(static + [hole, table, scene.agent_xml("robot", EGO_FOVY), scene.agent_xml("human", EGO_FOVY)])

    # ---- state ----------------------------------------------------------------------------
    def reset_state(self, rng: np.random.Generator, hole: int | None = None, table_x: float | None = 0.0,
                    robot: tuple[float, float] = (0.0, 1.25), human: tuple[float, float] = (0.0, 0.45),
                    human_moves: bool = False, swap_sides: bool = False) -> None:
        """`robot` and `human` are (x, z) eye positions on the far and near side (exchanged by
        `swap_sides`, so that the robot's data shows the human's side of the table).

        By default the robot brings the tabletop to the middle of the base (table_x = 0), so
        |d| <= 0.24 and the peg can be aligned within an episode; `table_x=None` draws it.
        """
        self.hole_index = int(rng.integers(len(HOLE_VALUES))) if hole is None else int(hole)
        self.hole_x = float(HOLE_VALUES[self.hole_index])
        if table_x is None:
            table_x = float(HOLE_VALUES[rng.integers(len(HOLE_VALUES))])
        self.table_x = float(np.round(table_x, 4))
        self.agent_xz = {"robot": np.array(robot, float), "human": np.array(human, float)}
        self.human_moves = human_moves
        self.agent_y = {"robot": AGENT_Y["human"], "human": AGENT_Y["robot"]} if swap_sides else dict(AGENT_Y)
        self.assembled = False
        self.answers: list[str] = []
        # Beliefs are over the hole position (static); d's distribution follows from table_x.
        self.robot_hole = np.ones(len(HOLE_VALUES), dtype=bool)
        self.human_hole = np.ones(len(HOLE_VALUES), dtype=bool)
        self.set_mocap("hole", np.array([self.hole_x, 0.0, BASE_TOP]))
        self._place()

    def _place(self) -> None:
        z = SEATED_Z if self.assembled else TABLE_Z
        self.set_mocap("table", np.array([self.table_x, 0.0, z]))
        self.set_mocap("hole_marker", np.array([marker_x(self.d), -0.2, MARKER_Z]))
        for agent, (x, ez) in self.agent_xz.items():
            eye = np.array([x, self.agent_y[agent], ez])
            # Look at the gap under the table from low seats, at the tabletop from high ones.
            target = np.array([x * 0.5, 0.0, 0.42 if ez < 0.8 else 0.55])
            self.place_agent(agent, eye, target)

    @property
    def d(self) -> float:
        return round(self.hole_x - self.table_x, 4)

    def visible_target(self) -> tuple[str, ...]:
        return ("socket", "socket_mouth")

    # ---- dialogue -------------------------------------------------------------------------
    def honest_answer(self, query: str) -> str:
        if query == "none":
            return "nothing"
        if not self.sees("human"):
            return "cannot_see"
        return d_bin(self.d)

    def consistent_holes(self, answer: str, table_x: float) -> np.ndarray:
        """Mask over hole positions an answer is true of, given where the table is."""
        if answer in ("nothing", "cannot_see"):
            return np.ones(len(HOLE_VALUES), dtype=bool)
        return np.array([d_bin(round(h - table_x, 4)) == answer for h in HOLE_VALUES])

    def receive_answer(self, query: str, answer: str) -> None:
        if answer in ("nothing", "cannot_see"):
            return
        self.answers.append(answer)
        self._learn(self.consistent_holes(answer, self.table_x))

    def _learn(self, told: np.ndarray) -> None:
        """Intersect the robot's belief with the hole positions `told` allows. Evidence may
        contradict the belief (a participant contradicting themselves, a push that fails where the
        belief said it would seat): the robot then trusts the latest. Evidence no hole position
        fits is ignored: nothing can be learnt from it."""
        mask = self.robot_hole & told
        if mask.any():
            self.robot_hole = mask
        elif told.any():
            self.robot_hole = told

    # ---- world ----------------------------------------------------------------------------
    def act(self, robot_action: str) -> None:
        if robot_action in ("table_left", "table_right") and not self.assembled:
            step = GRID if robot_action == "table_right" else -GRID
            self.table_x = float(np.clip(round(self.table_x + step, 4), -TABLE_LIMIT, TABLE_LIMIT))
        elif robot_action == "push_down":
            self.assembled = self.assembled or abs(self.d) < 1e-6
            if not self.assembled:  # the robot feels it not drop: the hole is not under the peg
                self._learn(np.abs(HOLE_VALUES - self.table_x) > 1e-6)
        elif robot_action.startswith("move_"):
            self._move("robot", robot_action)
        if self.human_moves:
            self._move("human", self.human_actions[self.rng.integers(len(self.human_actions))])
        self._place()

    def _move(self, agent: str, action: str) -> None:
        dx = {"move_left": -MOVE, "move_right": MOVE}.get(action, 0.0)
        dz = {"move_up": MOVE, "move_down": -MOVE}.get(action, 0.0)
        x, z = self.agent_xz[agent]
        self.agent_xz[agent] = np.array([np.clip(x + dx, *AGENT_X_RANGE), np.clip(z + dz, *AGENT_Z_RANGE)])

    def observe(self, visible: dict[str, bool]) -> None:
        seen = np.arange(len(HOLE_VALUES)) == self.hole_index
        if visible["robot"]:
            self.robot_hole = seen.copy()
        if visible["human"]:
            self.human_hole = seen.copy()

    def d_values(self) -> np.ndarray:
        return np.round(HOLE_VALUES - self.table_x, 4)

    def _bin_belief(self, hole_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        fine = normalise(hole_mask.astype(float))
        coarse = np.zeros(len(BIN_CLASSES))
        for p, d in zip(fine, self.d_values(), strict=True):
            coarse[BIN_CLASSES.index(d_bin(d))] += p
        return coarse, fine

    def truth(self, visible: dict[str, bool]) -> Truth:
        robot, robot_fine = self._bin_belief(self.robot_hole)
        human, human_fine = self._bin_belief(self.human_hole)
        return Truth(
            state={"table_x": self.table_x, "hole_x": self.hole_x, "d": self.d, "assembled": self.assembled,
                   "robot_xz": self.agent_xz["robot"].round(4).tolist(),
                   "human_xz": self.agent_xz["human"].round(4).tolist(), "answers": list(self.answers),
                   "swap_sides": self.agent_y["robot"] != AGENT_Y["robot"]},
            visible=dict(visible),
            classes=list(BIN_CLASSES),
            label=BIN_CLASSES.index(d_bin(self.d)),
            robot_belief=robot,
            human_belief=human,
            fine={"d_values": self.d_values(), "robot": robot_fine, "human": human_fine},
        )

    # ---- what d_chi reads beside y ---------------------------------------------------------
    def scene_specs(self) -> list[ModalitySpec]:
        # y shows d (peg to hole) but not where the table is, and the human's view shows both:
        # without it d_chi cannot draw the human's view (every method's visual PT was 2.05 nats).
        return [ModalitySpec("table_pos", "vector", (1,), "scene")]

    def scene_arrays(self, step: Step) -> dict[str, np.ndarray]:
        return {"table_pos": np.array([step.truth.state["table_x"] / TABLE_LIMIT], dtype=np.float32)}

    # ---- data collection ------------------------------------------------------------------
    def collection_options(self, rng: np.random.Generator) -> dict:
        # About half the robot's frames are taken low enough to see under the table.
        robot = (rng.uniform(*AGENT_X_RANGE), rng.uniform(*AGENT_Z_RANGE))
        human = (rng.uniform(*AGENT_X_RANGE), rng.uniform(*AGENT_Z_RANGE))
        return {"robot": robot, "human": human, "human_moves": True, "table_x": None}

    def random_action(self, rng: np.random.Generator) -> tuple[str, str]:
        action = self.robot_actions[rng.integers(len(self.robot_actions))]
        query = "where" if rng.random() < 0.6 else "none"
        return action, query

    def collection_answer(self, rng: np.random.Generator, query: str) -> str:
        """Honest, or (15 %) the coarser answer a participant may give."""
        honest = self.honest_answer(query)
        coarser = self.vocab.coarser.get(honest, ())
        return str(coarser[0]) if coarser and rng.random() < 0.15 else honest

    def collection_plan(self, rng: np.random.Generator, index: int) -> CollectionPlan:
        """The starting d-bin by episode index (balanced over the 7 bins); half the episodes are
        the session's condition (table at 0, robot high on the far side, human low on the near
        side, the session policy with 10 % random table moves), half of those with the sides
        exchanged (the robot low on the near side, where the human sits at test, aligning by its
        own view while the high human cannot see); the other half random poses and actions."""
        b = BIN_CLASSES[index % len(BIN_CLASSES)]

        def hole_in_bin(table_x: float) -> int:
            fits = [i for i, h in enumerate(HOLE_VALUES) if d_bin(round(float(h) - table_x, 4)) == b]
            return int(rng.choice(fits)) if fits else int(rng.integers(len(HOLE_VALUES)))

        if rng.random() < 0.5:
            options = self.collection_options(rng)
            # a (hole, table) pair whose d lies in the episode's bin, the table anywhere in reach
            reach = np.round(np.arange(-9, 10) * GRID, 4)
            pairs = [(i, float(tx)) for i, h in enumerate(HOLE_VALUES) for tx in reach
                     if d_bin(round(float(h) - float(tx), 4)) == b]
            hole, table_x = pairs[int(rng.integers(len(pairs)))]
            options.update(hole=hole, table_x=table_x, swap_sides=bool(rng.random() < 0.5))

            def act_random(step: Step) -> tuple[str, str, str]:
                action = self.robot_actions[rng.integers(len(self.robot_actions))]
                query = "where" if rng.random() < 0.8 else "none"
                return action, query, self.collection_answer(rng, query)

            return CollectionPlan("random", options, act_random)
        swapped = bool(rng.random() < 0.4)
        options = {"hole": hole_in_bin(0.0), "table_x": 0.0, "robot": (0.0, 1.25), "human": (0.0, 0.45)}
        if swapped:
            options.update(robot=(0.0, 0.45), human=(0.0, 1.25), swap_sides=True)
        policy = TableAssemblyPolicy()

        def act_session(step: Step) -> tuple[str, str, str]:
            if swapped:  # the robot sees the hole itself and aligns by its own view
                d = self.d
                action = "push_down" if abs(d) < 1e-6 else ("table_right" if d > 0 else "table_left")
                query = "where"
            else:
                action, query = policy.act(step)
            if rng.random() < 0.1:
                action = ("idle", "table_left", "table_right")[int(rng.integers(3))]
            return action, query, self.collection_answer(rng, query)

        return CollectionPlan("session", options, act_session)

    # ---- study and evaluation --------------------------------------------------------------
    @classmethod
    def session_policy(cls, **params) -> TableAssemblyPolicy:
        """Ask "where", move the table towards the answer, push it down once it is aligned."""
        if params:
            raise ValueError(f"unknown table_assembly policy parameter(s): {sorted(params)}")
        return TableAssemblyPolicy()

    @classmethod
    def honest_answer_for(cls, label: str, query: str) -> str:
        return label  # the bins are the answers

    @classmethod
    def decide(cls, classes: list[str], belief: np.ndarray, asking: bool, last: bool) -> str:
        """Push down when not asking and "aligned" is the most probable bin; move the table toward a
        side that holds more than half the belief; else idle."""
        left = sum(p for c, p in zip(classes, belief, strict=True) if c.startswith("left"))
        right = sum(p for c, p in zip(classes, belief, strict=True) if c.startswith("right"))
        if not asking and float(belief[classes.index("aligned")]) > max(left, right):
            return "push_down"
        if last:
            return "idle"  # a move now cannot be followed by a push
        return "table_right" if right > 0.5 else "table_left" if left > 0.5 else "idle"

    @classmethod
    def action_correct(cls, final_state: dict) -> bool:
        return bool(final_state.get("assembled"))

    @classmethod
    def test_block(cls) -> list[dict]:
        """Every one of the 13 holes once."""
        return [{"hole": h} for h in range(13)]

    @classmethod
    def test_plan(cls, cell: dict, reset_seed: int) -> TestPlan:
        """The cell's hole; the human on the near side, low enough to see socket and peg; the
        robot high, behind it."""
        hole = int(cell["hole"])
        return TestPlan("human_near_low", reset_seed, {"hole": hole, "table_x": 0.0, "human": (0.0, 0.45),
                                                      "robot": (0.0, 1.25)}, "hole", list(range(13)),
                        hidden=f"hole {hole}")

    def stream_resampling(self):
        """Only where the robot moved no table into the step: h is the bin of d = hole - table,
        which only the table's moves change, so an h that changes otherwise was a wrong
        hypothesis (chosen on the validation plans, docs/RESULTS.md)."""
        moves = [self.robot_actions.index(a) for a in ("table_left", "table_right")]
        return lambda arrays: not any(np.asarray(arrays["prev_action"])[i] > 0.5 for i in moves)

    def stream_prior_restarts(self) -> tuple[int, ...]:
        """t = 1: two views of the hole after an idle first step, a pair the robot in the human's
        seat never made in training (it moves from t = 0); chosen on the validation plans
        (docs/RESULTS.md: streams holding their view's class at t = 1, 0.57 against 0.89)."""
        return (1,)

    def test_actor(self, plan: TestPlan):
        return self.session_policy().act  # the robot of the study sessions

    def preview_episode(self, seed: int):
        step = self.reset(seed, hole=9, table_x=-0.12, human=(0.0, 0.45), robot=(0.0, 1.25))
        yield step
        policy = self.session_policy()  # the robot of the study sessions, with honest answers
        for _ in range(self.T - 1):
            step = self.step(*policy.act(step))
            yield step

    #: the bins differ by one 4 cm grid step (2-3 px): the instrument needs more renders and epochs
    classifier_settings = {"n_train_per_class": 400, "epochs": 30}

    def labelled_view(self, view: str, k: int, rng: np.random.Generator) -> np.ndarray | None:
        pairs = table_pairs()[k]
        hole, table_x = pairs[int(rng.integers(len(pairs)))]
        robot = (rng.uniform(*AGENT_X_RANGE), rng.uniform(*AGENT_Z_RANGE))
        # Ego: low seats, where the human may see under the table; visibility is then measured.
        z_hi = 0.8 if view == "ego" else AGENT_Z_RANGE[1]
        human = (rng.uniform(*AGENT_X_RANGE), rng.uniform(AGENT_Z_RANGE[0], z_hi))
        step = self.reset(int(rng.integers(2**31)), hole=hole, table_x=table_x, robot=robot, human=human)
        if rng.random() < 0.2:  # a pushed-down (assembled) table where d = 0 allows it
            step = self.step("push_down", "none")
        assert step.truth.label == k
        if view == "world":
            return step.images["world"]
        # d needs both ends: the socket (the task's "can see") and the peg above it.
        return step.images["human"] if step.truth.visible["human"] and self.sees("human", ("peg",)) else None
