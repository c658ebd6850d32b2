"""The `Task` interface: a MuJoCo world with robot, human and world cameras and exact beliefs.

A step happens in this order, the same in data collection and in study sessions:
  1. the robot asks `query` about the world as it is now; the human answers (from what their
     seat sees now) and the robot's belief is conditioned on the answer;
  2. the robot's action and the human's scheduled move change the world;
  3. MuJoCo renders every camera; visibility is measured from segmentation renders;
  4. each agent's belief is updated with what it now sees.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator

import mujoco
import numpy as np

from leapt.presets import TrainPreset
from leapt.spec import ModalitySpec
from participants.base import QueryPrompt
from study.tasks import scene
from study.tasks.render import BatchRenderer
from study.tasks.robot import RobotPolicy
from study.tasks.types import CollectionPlan, EvaluationFigures, Step, TestPlan, Truth
from study.tasks.vocab import Vocab

CAMERAS = ("robot", "human", "world")
SEG_MIN_PIXELS = 4  # at 128x128: a few pixels of the object make it "seen"


class Task(ABC):
    """Base class: owns the MuJoCo model, renderers, cameras and the step protocol.

    A task also declares everything the rest of the project needs to know about it (its display
    name and colour, seed key, training presets and model settings, the evaluation's target and
    figures, and for a study task its queries, human poses and robot policies), so nothing outside
    the task branches on its name (docs/ARCHITECTURE.md, "Adding a task")."""

    name: str
    display_name: str
    #: seeds the task's evaluation episodes, their methods and its classifiers' renders: an int no
    #: other registered task has (`study.tasks.seed_key`), so registering a task re-seeds no other
    seed_key: int
    colour: tuple[int, int, int] = (99, 99, 99)  #: RGB of the task in figures and the report
    presets: dict[str, TrainPreset]  #: training presets by name ("pilot", "paper")
    #: `leapt.models.base.ModelConfig` fields over its defaults: the settings the task's world
    #: models are built and checked with (`study.tasks.model_config`)
    model_settings: dict = {}
    #: initialisation seeds other than 0, per method (fixed before training, never chosen by results)
    train_seeds: dict[str, int] = {}
    gap_target: float = 0.2  #: the evaluation's target: belief-PT KL minus the exact-sampler limit, nats
    T: int
    vocab: Vocab
    robot_actions: tuple[str, ...]
    human_actions: tuple[str, ...]
    label_name: str
    label_classes: tuple[str, ...]
    hidden_geoms: tuple[str, ...]  # geoms whose visibility defines "can see"
    occluder_in_world_view: bool = False  # hide group 2 in the task-complete view
    #: the hidden state never changes within an episode (belief PT may then resample human streams
    #: with the robot particles, leapt.live.LiveBelief(resample_streams=...))
    static_hidden_state: bool = False

    def __init__(self, size: int = 64, seg_size: int = 128) -> None:
        self.size, self.seg_size = size, seg_size
        xml = scene.scene_xml(self.worldbody_xml(), size, seg_size, self.name)
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self._renderer = BatchRenderer(self.model, max(3 * size, 2 * seg_size), max(size, seg_size))
        self._options = {cam: self.scene_option(cam) for cam in CAMERAS}
        self._eyes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.t = 0
        self.rng = np.random.default_rng(0)

    # ---- scene plumbing -------------------------------------------------------------------
    def scene_option(self, camera: str) -> mujoco.MjvOption:
        """What `camera`'s seat sees of the scene (an agent never sees its own head)."""
        opt = mujoco.MjvOption()
        opt.geomgroup[:] = 1
        if camera in scene.AGENT_GROUP:
            opt.geomgroup[scene.AGENT_GROUP[camera]] = 0  # an agent does not see its own head
            opt.geomgroup[scene.GROUP_WORLD_MARKER] = 0
        elif self.occluder_in_world_view is False:
            opt.geomgroup[scene.GROUP_OCCLUDER] = 0
        return opt

    def geom_ids(self, names: tuple[str, ...] | list[str]) -> np.ndarray:
        return np.array([self.model.geom(n).id for n in names], dtype=np.int32)

    def set_mocap(self, body: str, pos: np.ndarray, quat: np.ndarray | None = None) -> None:
        mid = self.model.body(body).mocapid[0]
        self.data.mocap_pos[mid] = pos
        if quat is not None:
            self.data.mocap_quat[mid] = quat

    def mocap_pos(self, body: str) -> np.ndarray:
        return self.data.mocap_pos[self.model.body(body).mocapid[0]].copy()

    def place_agent(self, agent: str, eye: np.ndarray, target: np.ndarray) -> None:
        """Put an agent's camera at `eye` looking at `target`, its figure beneath the camera."""
        eye, target = np.asarray(eye, float), np.asarray(target, float)
        self._eyes[agent] = (eye, target)
        self.set_mocap(f"{agent}_eye", eye, scene.look_at_quat(eye, target))
        self.set_mocap(f"{agent}_body", eye)

    def pose(self, agent: str) -> np.ndarray:
        eye, target = self._eyes[agent]
        return scene.pose_vector(eye, target)

    def render_all(self, cameras: tuple[str, ...] = CAMERAS) -> dict[str, np.ndarray]:
        """RGB frames (uint8 HxWx3, the task's size) of several cameras in one batched pass."""
        frames = self._renderer.rgb(self.data, [(c, self._options[c]) for c in cameras], self.size)
        return dict(zip(cameras, frames, strict=True))

    def render(self, camera: str) -> np.ndarray:
        """RGB frame of one camera at the task's size, uint8 HxWx3."""
        return self.render_all((camera,))[camera]

    def segmentation_all(self, cameras: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Geom id per pixel (-1: background) at the segmentation size, batched over cameras."""
        maps = self._renderer.segmentation(self.data, [(c, self._options[c]) for c in cameras], self.seg_size)
        return dict(zip(cameras, maps, strict=True))

    def segmentation(self, camera: str) -> np.ndarray:
        return self.segmentation_all((camera,))[camera]

    def sees_all(self, cameras: tuple[str, ...], geoms: tuple[str, ...] | None = None) -> dict[str, bool]:
        """Whether each camera sees at least a few pixels of `geoms` (default: the hidden thing)."""
        ids = self.geom_ids(geoms or self.visible_target())
        return {c: int(np.isin(m, ids).sum()) >= SEG_MIN_PIXELS for c, m in self.segmentation_all(cameras).items()}

    def sees(self, camera: str, geoms: tuple[str, ...] | None = None) -> bool:
        return self.sees_all((camera,), geoms)[camera]

    def close(self) -> None:
        self._renderer.close()

    # ---- the step protocol ----------------------------------------------------------------
    def reset(self, seed: int, **options) -> Step:
        """Start an episode; `options` are task-specific test conditions."""
        self.rng = np.random.default_rng(seed)
        self.t = 0
        self.reset_state(self.rng, **options)
        return self._finish_step("nothing", "none", "idle")

    def step(self, robot_action: str = "idle", query: str = "none", answer: str | None = None) -> Step:
        """Advance one step: answer the query, act, render, update beliefs."""
        if robot_action not in self.robot_actions:
            raise ValueError(f"{self.name}: unknown robot action {robot_action!r}; expected one of {list(self.robot_actions)}")
        self.check_query(query)
        if answer is None:
            answer = self.honest_answer(query)
        self.check_answer(query, answer)
        self.receive_answer(query, answer)
        self.t += 1
        self.act(robot_action)
        return self._finish_step(answer, query, robot_action)

    def _finish_step(self, answer: str, query: str, action: str) -> Step:
        mujoco.mj_forward(self.model, self.data)
        images = self.render_all()
        visible = self.sees_all(("robot", "human"))
        self.observe(visible)
        return Step(
            t=self.t,
            images=images,
            poses={a: self.pose(a) for a in ("robot", "human")},
            message=answer,
            query=query,
            robot_action=action,
            truth=self.truth(visible),
            done=self.t >= self.T - 1,
        )

    def prompt(self, query: str, episode: int = 0) -> QueryPrompt:
        """The robot's query as the human seat sees it now, with the honest answer."""
        self.check_query(query)
        return QueryPrompt(
            task=self.name,
            episode=episode,
            step=self.t + 1,
            query=query,
            text=self.vocab.query_text[query],
            options=self.vocab.answer_options(query),
            honest_answer=self.honest_answer(query),
            frame=self.render("human"),
        )

    def check_query(self, query: str) -> None:
        if query not in self.vocab.queries:
            raise ValueError(f"{self.name}: unknown query {query!r}; expected one of {list(self.vocab.queries)}")

    def check_answer(self, query: str, answer: str) -> None:
        if answer not in self.vocab.options[query]:
            raise ValueError(f"{self.name}: {answer!r} is not an answer to query {query!r}; options {list(self.vocab.options[query])}")

    # ---- what each task defines -----------------------------------------------------------
    @abstractmethod
    def worldbody_xml(self) -> str:
        """MJCF of the task's bodies (agents included)."""

    @abstractmethod
    def reset_state(self, rng: np.random.Generator, **options) -> None:
        """Draw the episode's state, place every body, reset both beliefs."""

    @abstractmethod
    def visible_target(self) -> tuple[str, ...]:
        """Names of the geoms whose visibility decides whether an agent 'can see'."""

    @abstractmethod
    def honest_answer(self, query: str) -> str:
        """What a truthful person in the human seat answers to `query` now."""

    @abstractmethod
    def receive_answer(self, query: str, answer: str) -> None:
        """Condition the robot's belief on the answer it heard."""

    @abstractmethod
    def act(self, robot_action: str) -> None:
        """Apply the robot's action and the human's move for this step."""

    @abstractmethod
    def observe(self, visible: dict[str, bool]) -> None:
        """Update each agent's belief with what it sees now."""

    @abstractmethod
    def truth(self, visible: dict[str, bool]) -> Truth:
        """The ground truth of the current step."""

    @abstractmethod
    def random_action(self, rng: np.random.Generator) -> tuple[str, str]:
        """A random (robot action, query) for data collection."""

    def collection_options(self, rng: np.random.Generator) -> dict:
        """Reset options used for random-action data collection (default: none)."""
        return {}

    def collection_plan(self, rng: np.random.Generator, index: int) -> CollectionPlan:
        """How training episode ``index`` is collected: reset options and the robot's behaviour.

        The default is a random-action episode; tasks override it to balance the hidden state by
        ``index`` and to mix in the session's own policy and the test conditions (SPEC §4)."""
        return CollectionPlan("random", self.collection_options(rng), lambda step: (*self.random_action(rng), None))

    # ---- what the study and the evaluation ask of a task -----------------------------------
    #: participants answer this task's queries in study sessions (it has a session policy)
    study_task: bool = False
    #: the parameters its scripted session policy takes (protocol `[robot.<task>]` keys beside
    #: the generic policy, query_cost and belief)
    policy_params: tuple[str, ...] = ()
    #: the queries the information-gain robot chooses from (besides asking nothing)
    candidate_queries: tuple[str, ...] = ()
    #: named human poses of a query design: name -> reset options (both poses are in the data)
    human_poses: dict[str, dict] = {}
    #: the robot action (prefix) that commits it to one hypothesis (the episode measures)
    commit_prefix: str = ""

    @classmethod
    def session_policy(cls, **params) -> RobotPolicy:
        """The scripted robot of the study sessions (`study.tasks.make_policy`), with its parameters."""
        raise ValueError(f"no robot policy for task {cls.name!r}: it is not a study task")

    @classmethod
    def policy_param_problem(cls, key: str, value: object) -> tuple[str, str] | None:
        """(problem, fix) for a bad value of the scripted policy's parameter `key`; None if fine."""
        return None

    @classmethod
    def honest_answer_for(cls, label: str, query: str) -> str:
        """The honest answer to `query` when the hidden state is class `label` (the IG robot's model)."""
        raise ValueError(f"task {cls.name!r} has no answer model: it is not a study task")

    @classmethod
    def decide(cls, classes: list[str], belief: np.ndarray, asking: bool, last: bool) -> str:
        """The information-gain robot's action from its belief over `classes`, whether it asks this
        step and whether this is its last decision (:attr:`commit_prefix` commits it)."""
        raise ValueError(f"task {cls.name!r} has no information-gain robot: it is not a study task")

    @classmethod
    def action_correct(cls, final_state: dict) -> bool:
        """Whether the committed action was right, from the episode's final `Truth.state`."""
        raise ValueError(f"task {cls.name!r} has no committing action: it is not a study task")

    @classmethod
    @abstractmethod
    def test_block(cls) -> list[dict]:
        """Every hidden-state cell of the evaluation once (walked in whole blocks, seeded order)."""

    @classmethod
    @abstractmethod
    def test_plan(cls, cell: dict, reset_seed: int) -> TestPlan:
        """The test episode of one `test_block` cell under the paper's test condition."""

    @abstractmethod
    def test_actor(self, plan: TestPlan) -> Callable[[Step], tuple[str, str]]:
        """How the robot acts in an evaluation episode: ``act(step) -> (action, query)``."""

    #: the evaluation also scores per-stream belief accuracy (the False-Belief test's measure)
    belief_accuracy_measured: bool = False
    #: the evaluation's latent PCA figure and sample sheet of this task (None: it gets neither)
    evaluation_figures: EvaluationFigures | None = None
    #: its classifiers' training sizes (`study.instrument.classifiers.TrainConfig` fields over the defaults)
    classifier_settings: dict = {}

    @abstractmethod
    def labelled_view(self, view: str, k: int, rng: np.random.Generator) -> np.ndarray | None:
        """One labelled example for the evaluation classifiers (`study.instrument.classifiers`): a fresh
        random state of class ``k`` and its "world" (task-complete) image, or for "ego" the view
        of an agent that can see the hidden thing; None when this draw does not show it."""

    @abstractmethod
    def preview_episode(self, seed: int) -> Iterator[Step]:
        """The task's test condition as the paper shows it, with honest answers (the contact
        sheets of `leapt-study tasks preview`): the reset step, then one per step."""

    #: Whether belief-PT human streams are fed the dialogue (the robot's query and the human's own
    #: answer), chosen per task by measurement (docs/MODELS.md, "What the human streams are fed").
    streams_hear_dialogue: bool = True

    def stream_resampling(self) -> bool | Callable[[dict], bool]:
        """When belief PT may resample the human streams with the robot particles (`leapt.live.
        LiveBelief(resample_streams=...)`): at every step where the hidden state is static, never by
        default; a task whose robot actions move it gives a predicate over a step's arrays that is
        true where no action moved it into that step."""
        return self.static_hidden_state

    def stream_prior_restarts(self) -> tuple[int, ...]:
        """The steps at which belief PT's human streams run their prior's first-step path (no
        previous latent; `leapt.live.LiveBelief(stream_prior_restarts=...)`): none by default."""
        return ()

    def stream_rules(self) -> dict[str, bool | Callable[[dict], bool] | tuple[int, ...]]:
        """Belief PT's human-stream rules as `leapt.live.LiveBelief` keywords (sessions, evaluation)."""
        return {"resample_streams": self.stream_resampling(), "stream_prior_restarts": self.stream_prior_restarts()}

    def human_stream_inputs(self, step: Step, dialogue: bool | None = None) -> dict[str, np.ndarray]:
        """Inference inputs that belief-PT human streams receive instead of the robot's. With ``dialogue``
        (default: :attr:`streams_hear_dialogue`) the human hears the robot's query and knows the answer
        they gave, so the streams get the robot's message and query; without it they get none (message
        "nothing", query "none"). Tasks override this for what the human does not perceive."""
        if self.streams_hear_dialogue if dialogue is None else dialogue:
            return {}
        return {"message": self.vocab.encode_answer("nothing"), "query": self.vocab.encode_query("none")}

    # ---- modality description for the models ----------------------------------------------
    def modality_specs(self) -> list[ModalitySpec]:
        s = self.size
        k = len(self.label_classes)
        return [
            ModalitySpec("robot_image", "image", (s, s, 3), "ego"),
            ModalitySpec("robot_pose", "vector", (5,), "pose"),
            ModalitySpec("human_image", "image", (s, s, 3), "other_ego"),
            ModalitySpec("human_pose", "vector", (5,), "other_pose"),
            ModalitySpec("world_image", "image", (s, s, 3), "complete"),
            ModalitySpec("message", "vector", (len(self.vocab.answers),), "message"),
            ModalitySpec("query", "vector", (len(self.vocab.queries),), "query"),
            ModalitySpec("prev_action", "vector", (len(self.robot_actions),), "action"),
            ModalitySpec(f"label_{self.label_name}", "index", (), "label"),
            ModalitySpec("robot_belief", "vector", (k,), "truth"),
            ModalitySpec("human_belief", "vector", (k,), "truth"),
            *self.scene_specs(),
        ]

    def scene_specs(self) -> list[ModalitySpec]:
        """State the robot knows that the task-complete view does not show, which d_chi reads
        beside the pose (role ``scene``); none by default."""
        return []

    def scene_arrays(self, step: Step) -> dict[str, np.ndarray]:
        """This step's values of :meth:`scene_specs`."""
        return {}

    def step_arrays(self, step: Step) -> dict[str, np.ndarray]:
        """One step as the arrays named by :meth:`modality_specs`."""
        action = np.zeros(len(self.robot_actions), dtype=np.float32)
        action[self.robot_actions.index(step.robot_action)] = 1.0
        return {
            "robot_image": step.images["robot"],
            "robot_pose": step.poses["robot"],
            "human_image": step.images["human"],
            "human_pose": step.poses["human"],
            "world_image": step.images["world"],
            "message": self.vocab.encode_answer(step.message),
            "query": self.vocab.encode_query(step.query),
            "prev_action": action,
            f"label_{self.label_name}": np.int64(step.truth.label),
            "robot_belief": step.truth.robot_belief.astype(np.float32),
            "human_belief": step.truth.human_belief.astype(np.float32),
            **self.scene_arrays(step),
        }


def normalise(p: np.ndarray) -> np.ndarray:
    """p / sum(p); refuses an all-zero belief (an impossible observation) loudly."""
    total = float(p.sum())
    if total <= 0:
        raise RuntimeError("belief update produced an impossible observation (all hypotheses ruled out)")
    return p / total
