"""The four methods: gradients reach every parameter, inference is causal, shapes are right."""

import numpy as np
import pytest
import torch
from synthetic import make_dataset

from leapt.data import to_batch
from leapt.live import LiveBelief
from leapt.models import METHODS, ModelConfig, build_model
from leapt.perspective import PerspectiveModel

SMALL = ModelConfig(channels=(8, 8, 16, 16), embed=32, hidden=32, s_dim=6, h_classes=8, heads=2, layers=1, max_len=8)


@pytest.fixture(autouse=True)
def _threads():
    torch.set_num_threads(1)
    torch.manual_seed(0)


@pytest.fixture(scope="module")
def ds():
    return make_dataset(episodes=6, T=4, size=32, seed=1)


def _all_configs():
    return [SMALL, ModelConfig(**{**SMALL.to_dict(), "channels": (8, 8, 16, 16), "prior_prev_h": True}),
            ModelConfig(**{**SMALL.to_dict(), "channels": (8, 8, 16, 16), "prior_feat": True})]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("cfg_i", [0, 1, 2])
def test_every_parameter_gets_a_gradient(ds, method, cfg_i):
    cfg = _all_configs()[cfg_i]
    model = build_model(method, ds.specs, cfg).train()
    loss, metrics = model.loss(to_batch(ds, np.arange(6)))
    assert torch.isfinite(loss) and metrics["loss"] == pytest.approx(float(loss.detach()))
    loss.backward()
    dead = [n for n, p in model.named_parameters() if p.grad is None or float(p.grad.abs().sum()) == 0.0]
    assert not dead, f"{method}: parameters without gradient: {dead}"


def test_perspective_every_parameter_gets_a_gradient(ds):
    model = PerspectiveModel(ds.specs, SMALL)
    loss, _ = model.loss(to_batch(ds, np.arange(6)))
    loss.backward()
    dead = [n for n, p in model.named_parameters() if p.grad is None or float(p.grad.abs().sum()) == 0.0]
    assert not dead


def _features(model, batch):
    """The inference features as in training (Baseline-S with its y inputs present)."""
    if model.method == "baseline_s":
        return model._features(batch, drop=False)
    return model.inference(model.encoder(batch))


def _perturb_after(batch, t):
    out = {k: v.clone() for k, v in batch.items()}
    for v in out.values():
        if v.dtype == torch.uint8:
            v[:, t + 1 :] = torch.randint(0, 256, v[:, t + 1 :].shape, dtype=torch.uint8)
        else:
            v[:, t + 1 :] = torch.randn_like(v[:, t + 1 :].float())
    return out


@pytest.mark.parametrize("method", METHODS)
def test_inference_is_causal(ds, method):
    """Changing observations after step t leaves the features and belief at 1..t unchanged."""
    model = build_model(method, ds.specs, SMALL).eval()
    batch = to_batch(ds, np.arange(3))
    t = 1
    other = _perturb_after(batch, t)
    with torch.no_grad():
        f1, f2 = _features(model, batch), _features(model, other)
    torch.testing.assert_close(f1[:, : t + 1], f2[:, : t + 1])
    assert not torch.allclose(f1[:, t + 1 :], f2[:, t + 1 :])
    # the live belief (robot particles) too, under the same seed
    beliefs = []
    for b in (batch, other):
        live = LiveBelief(model, n=4, seed=3)
        for step in range(t + 1):
            parts = live.observe({k: v[0, step] for k, v in b.items()})
        beliefs.append(parts)
    for k in beliefs[0]:
        torch.testing.assert_close(beliefs[0][k], beliefs[1][k])


@pytest.mark.parametrize("method", METHODS)
def test_live_steps_match_training_features(ds, method):
    """Step-by-step inference computes the same features as the whole-sequence pass."""
    model = build_model(method, ds.specs, SMALL).eval()
    batch = to_batch(ds, np.arange(2))
    with torch.no_grad():
        e = model.encode_step(batch) if method == "baseline_s" else model.encoder(batch)
        full = model.inference(e)
        state = model.inference.init_state(2)
        steps = []
        for t in range(e.shape[1]):
            f, state = model.inference.step(e[:, t], state)
            steps.append(f)
    torch.testing.assert_close(torch.stack(steps, 1), full, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("B,T", [(1, 1), (2, 3), (3, 5)])
@pytest.mark.parametrize("method", METHODS)
def test_shapes_and_valid_params(B, T, method):
    ds = make_dataset(episodes=B, T=T, size=32, seed=2)
    model = build_model(method, ds.specs, SMALL).eval()
    batch = to_batch(ds, np.arange(B))
    with torch.no_grad():
        e = model.encoder(batch)
        assert e.shape == (B, T, SMALL.embed)
        feat = model.inference(model.encode_step(batch) if method == "baseline_s" else e)
        assert feat.shape == (B, T, model.inference.out_dim)
        lat = model.posterior_world(batch)
        y = model.y_dec["world_image"](model.world_latent(lat))
        assert y.shape == (B, T, 3, 32, 32)
        if method.startswith("leapt"):
            from leapt.dists import Gaussian, OneHotCategorical

            q_s = Gaussian.from_params(model.post_s(feat))
            assert q_s.mean.shape == (B, T, SMALL.s_dim) and bool((q_s.std > 0).all())
            q_h = OneHotCategorical.from_logits(model.post_h(model.y_encoder(batch)), SMALL.h_groups)
            assert q_h.probs.shape == (B, T, 1, SMALL.h_classes)
            torch.testing.assert_close(q_h.probs.sum(-1), torch.ones(B, T, 1))
            x = model.x_dec["robot_image"](lat["s"])
            assert x.shape == (B, T, 3, 32, 32)
            p_s = Gaussian.from_params(model.prior_s(torch.zeros(B, T, model.prior_s[0].in_features)))
            assert bool((p_s.std > 0).all())
        elif method == "baseline_s":
            from leapt.dists import Gaussian

            q = Gaussian.from_params(model.post_z(feat))
            assert q.mean.shape == (B, T, SMALL.s_dim) and bool((q.std > 0).all())
            p = Gaussian.from_params(model.prior_z(torch.zeros(B, T, model.prior_z[0].in_features)))
            assert bool((p.std > 0).all())


@pytest.mark.parametrize("method", METHODS)
def test_live_api_returns_n_particles(ds, method):
    model = build_model(method, ds.specs, SMALL)
    pt = PerspectiveModel(ds.specs, SMALL)
    live = LiveBelief(model, pt, n=5, seed=0)
    with pytest.raises(RuntimeError):
        live.sample_world()
    for t in range(3):
        step = {k: v[0, t] for k, v in ds.arrays.items()}
        parts = live.observe(step)
        assert all(v.shape[0] == 5 for v in parts.values())
    assert live.sample_world()["world_image"].shape == (5, 32, 32, 3)
    assert live.sample_world(2)["world_image"].dtype == torch.uint8
    view = live.predict_human_view(ds.arrays["human_pose"][0, 2], 3)
    assert view["robot_image"].shape == (3, 32, 32, 3)
    assert live.predict_human_belief(4)["world_image"].shape == (4, 32, 32, 3)
    with pytest.raises(ValueError):
        live.sample_world(6)


def test_leapt_samples_vary_baseline_d_does_not(ds):
    torch.manual_seed(0)
    step = {k: v[0, 0] for k, v in ds.arrays.items()}
    leapt = LiveBelief(build_model("leapt_gru", ds.specs, SMALL), n=16, seed=0)
    leapt.observe(step)
    assert leapt.robot["particles"]["h"].argmax(-1).unique().numel() > 1
    det = LiveBelief(build_model("baseline_d", ds.specs, SMALL), n=4, seed=0)
    z = det.observe(step)["z"]
    torch.testing.assert_close(z, z[:1].expand_as(z))


def test_missing_modality_is_a_clear_error():
    from leapt.spec import ModalitySpec

    specs = [ModalitySpec("robot_pose", "vector", (5,), "pose"), ModalitySpec("world_image", "image", (32, 32, 3), "complete")]
    with pytest.raises(ValueError, match="ego image"):
        build_model("leapt_gru", specs, SMALL)


@pytest.mark.parametrize("method", ["leapt_gru", "baseline_s"])
def test_particles_keep_their_sampling_noise_over_an_episode(ds, method):
    """Particle identity: the noise drawn at the first step is reused at every later step, so
    belief-PT stream i follows robot particle i; a new episode draws new noise."""
    live = LiveBelief(build_model(method, ds.specs, SMALL), n=6, seed=0, track_human=False)
    live.observe({k: v[0, 0] for k, v in ds.arrays.items()})
    first = {k: v.clone() for k, v in live.robot["noise"].items()}
    assert first and all(v.shape[0] == 6 for v in first.values())
    live.observe({k: v[0, 1] for k, v in ds.arrays.items()})
    for k, v in live.robot["noise"].items():
        torch.testing.assert_close(v, first[k])
    live.reset(seed=1)
    live.observe({k: v[0, 0] for k, v in ds.arrays.items()})
    assert any(not torch.equal(live.robot["noise"][k], first[k]) for k in first)


def test_human_stream_inputs_can_be_overridden(ds):
    model = build_model("leapt_gru", ds.specs, SMALL)
    pt = PerspectiveModel(ds.specs, SMALL)
    step = {k: v[0, 0] for k, v in ds.arrays.items()}
    other = (int(np.argmax(step["message"])) + 1) % step["message"].shape[-1]
    silent = {"message": np.eye(step["message"].shape[-1], dtype=np.float32)[other]}
    a, b = LiveBelief(model, pt, n=4, seed=0), LiveBelief(model, pt, n=4, seed=0)
    a.observe(step)
    b.observe(step, human=silent)
    torch.testing.assert_close(a.robot["particles"]["s"], b.robot["particles"]["s"])  # the robot is unchanged
    assert not torch.equal(a.human["particles"]["s"], b.human["particles"]["s"])  # the human streams heard otherwise
    with pytest.raises(KeyError, match="not an inference input"):
        LiveBelief(model, pt, n=4, seed=0).observe(step, human={"world_image": step["world_image"]})


def test_changed_particles_continue_a_stream_that_held_their_new_hypothesis():
    eye = torch.eye(4)
    before = eye[[0, 1, 2, 3, 0]]  # particle codes at t-1
    after = eye[[0, 1, 1, 3, 2]]  # particle 2 moved 2->1, particle 4 moved 0->2
    torch.manual_seed(0)
    idx = LiveBelief._ancestors(before, after)
    assert idx[[0, 1, 3]].tolist() == [0, 1, 3]  # unchanged particles keep their own stream
    assert idx[2].item() == 1  # the only stream whose particle held code 1
    assert idx[4].item() == 2  # the only stream whose particle held code 2
    lonely = LiveBelief._ancestors(eye[[0, 0]], eye[[0, 3]])  # nobody held code 3: keep its own
    assert lonely.tolist() == [0, 1]


def test_a_resampling_predicate_decides_per_step(ds, monkeypatch):
    """`resample_streams` as a predicate over the step's arrays: the streams are resampled at the
    steps where it is true (from the second step on) and at no other."""
    model = build_model("leapt_gru", ds.specs, SMALL)
    calls = []
    select = model.select_streams
    monkeypatch.setattr(model, "select_streams", lambda state, idx: calls.append(len(idx)) or select(state, idx))
    steps = [{k: v[0, t] for k, v in ds.arrays.items()} for t in range(4)]
    allowed = [id(steps[2]), id(steps[3])]
    live = LiveBelief(model, PerspectiveModel(ds.specs, SMALL), n=3, seed=0,
                      resample_streams=lambda arrays: id(arrays) in allowed)
    for t, step in enumerate(steps):
        live.observe(step)
        assert len(calls) == max(0, t - 1)


def test_a_first_step_prior_reads_no_previous_latent(ds):
    model = build_model("leapt_gru", ds.specs, SMALL).eval()
    step = {k: torch.as_tensor(v[0, :1]) for k, v in ds.arrays.items() if k in [s.name for s in model.input_specs]}
    with torch.no_grad():
        state = model.observe(model.init_belief(64, streams=1), step)
        restarted = model.observe(state, step, first_step_prior=True)
        want = model.observe(dict(state, prev=None), step)
        carried = model.observe(state, step)
    assert all(torch.equal(restarted["particles"][k], want["particles"][k]) for k in want["particles"])
    assert not torch.equal(restarted["particles"]["h"], carried["particles"]["h"])  # the previous latent mattered


def test_stream_prior_restarts_change_the_human_streams_at_their_steps_only(ds):
    """The streams' prior starts over at t = 2: their h differs there and nowhere else (the prior
    reads no h_{t-1}, so t = 3 is as before); the robot's particles never change."""
    model, pt = build_model("leapt_gru", ds.specs, SMALL), PerspectiveModel(ds.specs, SMALL)
    plain, restarted = (LiveBelief(model, pt, n=8, seed=0, stream_prior_restarts=r) for r in ((), (2,)))
    for t in range(4):
        step = {k: v[0, t] for k, v in ds.arrays.items()}
        robot = [live.observe(step)["h"] for live in (plain, restarted)]
        human = [live.human["particles"]["h"] for live in (plain, restarted)]
        assert torch.equal(*robot)
        assert torch.equal(*human) is (t != 2), t


def test_select_streams_gathers_every_per_stream_state(ds):
    for method in ("leapt_gru", "leapt_transformer"):
        model = build_model(method, ds.specs, SMALL)
        live = LiveBelief(model, PerspectiveModel(ds.specs, SMALL), n=3, seed=0)
        live.observe({k: v[0, 0] for k, v in ds.arrays.items()})
        idx = torch.tensor([2, 2, 0])
        moved = model.select_streams(live.human, idx)
        state = live.human["inf"]
        want = state[:, idx] if method == "leapt_gru" else state[idx]
        torch.testing.assert_close(moved["inf"], want)
        torch.testing.assert_close(moved["prev"]["h"], live.human["prev"]["h"][idx])
        assert moved["noise"] is live.human["noise"]  # each stream keeps its own noise


def _with_scene(ds):
    """The synthetic dataset plus a scene modality (state the robot knows that y does not show)."""
    from leapt.dataset_io import Dataset
    from leapt.spec import ModalitySpec

    E, T = ds.arrays["world_image"].shape[:2]
    scene = np.linspace(-1, 1, E * T, dtype=np.float32).reshape(E, T, 1)
    return Dataset([*ds.specs, ModalitySpec("table_pos", "vector", (1,), "scene")],
                   {**ds.arrays, "table_pos": scene}, ds.manifest)


def test_perspective_reads_the_scene_state(ds):
    """d_chi's view depends on the scene input (Table-Assembly: where the table is), a missing
    scene input is a clear error, and a world model never reads it."""
    sds = _with_scene(ds)
    pt = PerspectiveModel(sds.specs, SMALL).eval()
    world = {"world_image": torch.as_tensor(sds.arrays["world_image"][0, :2])}
    pose = torch.as_tensor(sds.arrays["robot_pose"][0, :2])
    left = pt(dict(world, table_pos=torch.full((2, 1), -1.0)), pose)["robot_image"]
    right = pt(dict(world, table_pos=torch.full((2, 1), 1.0)), pose)["robot_image"]
    assert not torch.allclose(left, right)
    with pytest.raises(KeyError, match="scene state"):
        pt(world, pose)
    loss, _ = pt.loss(to_batch(sds, np.arange(6)))
    loss.backward()
    assert float(pt.pose_mlp[0].weight.grad[:, -1].abs().sum()) > 0  # the scene column learns
    model = build_model("leapt_gru", sds.specs, SMALL)
    assert "table_pos" not in [s.name for s in model.input_specs]


def test_live_belief_passes_the_scene_state_to_d_chi(ds):
    sds = _with_scene(ds)
    model, pt = build_model("leapt_gru", sds.specs, SMALL), PerspectiveModel(sds.specs, SMALL)
    step = {k: v[0, 0] for k, v in sds.arrays.items()}
    views = []
    for value in (-1.0, 1.0):
        live = LiveBelief(model, pt, n=3, seed=0)
        live.observe(dict(step, table_pos=np.array([value], np.float32)))
        views.append(live.predict_human_view(step["human_pose"], 3)["robot_image"])
    assert not torch.equal(views[0], views[1])
    with pytest.raises(KeyError, match="scene inputs"):
        LiveBelief(model, pt, n=3, seed=0).observe({k: v for k, v in step.items() if k != "table_pos"})


@pytest.mark.parametrize("prior_feat", [False, True])
def test_the_h_prior_reads_the_ego_history_only_when_asked(ds, prior_feat):
    """With `prior_feat` p(h_t | ...) also reads v(x_1:t); without it, only s, a, m (and h_{t-1})."""
    cfg = ModelConfig(**{**SMALL.to_dict(), "channels": (8, 8, 16, 16), "prior_feat": prior_feat})
    model = build_model("leapt_gru", ds.specs, cfg).eval()
    n, s = 3, torch.randn(3, cfg.s_dim)
    args = (s, torch.zeros_like(s), torch.zeros(n, model.h_dim), torch.zeros(n, model.act_dim),
            torch.zeros(n, model.msg_dim), torch.zeros(n, model.msg_dim), torch.ones(n, 1))
    feat = torch.randn(n, model.inference.out_dim)
    a = model.h_prior(*args, feat).probs
    b = model.h_prior(*args, feat + 1.0).probs
    assert torch.allclose(a, b) is not prior_feat


@pytest.mark.parametrize("prior_prev_s", [True, False])
def test_the_h_prior_reads_the_previous_s_only_when_asked(ds, prior_prev_s):
    """`prior_prev_s=False` drops s_{t-1} from p(h_t | ...); the default reads it."""
    cfg = ModelConfig(**{**SMALL.to_dict(), "channels": (8, 8, 16, 16), "prior_prev_s": prior_prev_s})
    model = build_model("leapt_gru", ds.specs, cfg).eval()
    n, s = 3, torch.randn(3, cfg.s_dim)
    rest = (torch.zeros(n, model.h_dim), torch.zeros(n, model.act_dim), torch.zeros(n, model.msg_dim),
            torch.zeros(n, model.msg_dim), torch.zeros(n, 1), torch.zeros(n, model.inference.out_dim))
    a = model.h_prior(s, torch.zeros_like(s), *rest).probs
    b = model.h_prior(s, torch.randn_like(s) * 3.0, *rest).probs
    assert torch.allclose(a, b) is not prior_prev_s


def test_every_registry_entry_names_a_world_model_and_real_settings():
    """Each method's entry builds a WorldModel and reads ModelConfig fields only; every field is
    read by some method (a new setting must say which methods it concerns)."""
    from dataclasses import fields

    from leapt.methods import REGISTRY, SHARED
    from leapt.models import WorldModel

    known = {f.name for f in fields(ModelConfig)}
    assert set(SHARED) <= known
    for name, entry in REGISTRY.items():
        assert issubclass(entry.model_class(), WorldModel), name
        assert set(entry.reads) <= known and set(SHARED) <= set(entry.reads), name
    assert set().union(*(e.reads for e in REGISTRY.values())) == known
