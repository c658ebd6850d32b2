"""Shipped models (models/pilot): the format, the exporter, refusal of altered or stale files,
and, when models/pilot is present, that the shipped set is complete, current and reproduces its
held-out figures.

Tolerances: recomputing a world model's held-out metrics on the shipped held-out episodes must
agree with its sidecar to |now - sidecar| <= shipped.RTOL (2 %) x max(1, |sidecar|); a
classifier's accuracy on the first renders of its held-out stream may be at most
shipped.ACCURACY_TOLERANCE (0.10) below the sidecar's held-out accuracy.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

import study.tasks
from leapt.config import ModelConfig, config_read
from leapt.train import evaluate, read_checkpoint
from study.cli import main
from study.tasks import TASK_NAMES, make_task, model_config
from study.trained import shipped
from study.trained.export import export_task

ROOT = Path(__file__).resolve().parents[1]
PILOT = ROOT / "models" / "pilot"
SMOKE = ROOT / "protocols" / "smoke.toml"
TASK = "fetch_tool"


# ---- the format and the exporter, on tiny models trained here -------------------------------------
@pytest.fixture(scope="module")
def env(exported):
    """The session's tiny models (conftest.py), exported: {"root", "ckpt", "models"}; read-only."""
    assert exported["models"].joinpath(TASK).is_dir()
    return exported


@pytest.fixture
def copy(env, tmp_path):
    """A private copy of the exported folder to damage."""
    dst = tmp_path / "models"
    shutil.copytree(env["models"], dst)
    return dst


def _specs(task: str = TASK):
    t = make_task(task)
    try:
        return t.modality_specs()
    finally:
        t.close()



def _code_model_config(monkeypatch, fn) -> None:
    """Pretend the code's model config changed: every loader that checks it reads `fn`."""
    import study.trained.store

    for module in (study.tasks, shipped, study.trained.store):
        monkeypatch.setattr(module, "model_config", fn)

def test_export_writes_weights_only_files_and_full_sidecars(env):
    folder, ckpt = env["models"] / TASK, env["ckpt"]
    manifest = json.loads((env["root"] / "data" / TASK / "manifest.json").read_text())
    for name in shipped.all_names():
        weights, side = folder / f"{name}.safetensors", folder / f"{name}.json"
        data = weights.read_bytes()
        header_len = int.from_bytes(data[:8], "little")
        header = json.loads(data[8:8 + header_len])  # a safetensors file: JSON header + raw tensors
        assert not any("optim" in k or "rng" in k for k in header), name
        assert b"\x80\x04" not in data[:2] and not data.startswith(b"PK")  # neither a pickle nor a torch zip
        s = json.loads(side.read_text())
        assert s["weights"]["sha256"] == shipped.file_sha256(weights)
        assert s["code_version"] and s["train_seed"] == 0 and s["preset"] == "pilot"
        if name in shipped.WORLD_NAMES:
            ck = read_checkpoint(ckpt / TASK / f"{name}.pt")
            assert s["weights"]["dtype"] == "bfloat16"
            assert s["config"] == model_config(TASK).to_dict()
            assert s["dataset_checksum"] == manifest["checksum"] == ck["dataset_checksum"]
            assert s["heldout"]["metrics"] == ck["history"][-1]["val"]
            assert s["heldout"]["sample"]["episodes"] == sorted(ck["val_episodes"])[: shipped.SAMPLE_EPISODES]
        else:
            assert s["weights"]["dtype"] == "float32" and s["heldout"]["renders"] > 0
    # bf16 halves the world models: about 2 bytes per parameter
    gru = json.loads((folder / "leapt_gru.json").read_text())["weights"]
    assert gru["bytes"] < 2.1 * gru["parameters"]
    assert shipped.folder_bytes(env["models"]) <= shipped.SIZE_LIMIT_BYTES


def test_loaded_weights_are_the_trained_ones_rounded_to_bf16(env):
    ck = read_checkpoint(env["ckpt"] / TASK / "baseline_s.pt")
    module, _ = shipped.load_world(env["models"], TASK, "baseline_s", _specs())
    got = module.state_dict()
    assert set(got) == set(ck["state_dict"])
    for k, v in ck["state_dict"].items():
        torch.testing.assert_close(got[k], v.to(torch.bfloat16).float(), rtol=0, atol=0, msg=k)
    assert any(not torch.equal(got[k], v) for k, v in ck["state_dict"].items())  # really rounded


def test_loaded_classifier_predicts_as_the_trained_one(env):
    from study.instrument.classifiers import Classifier, checkpoint_path, render_set

    orig = Classifier.load(checkpoint_path(TASK, "world", env["ckpt"] / "classifiers"))
    clf = shipped.load_classifier(env["models"], TASK, "world")
    x, _ = render_set(TASK, "world", 1, seed=123)
    np.testing.assert_array_equal(clf.predict(x), orig.predict(x))
    with torch.no_grad():
        torch.testing.assert_close(clf.model(torch.zeros(1, 3, 64, 64)), orig.model(torch.zeros(1, 3, 64, 64)))


def test_heldout_figures_reproduce_from_the_shipped_episodes(env):
    sample = shipped.load_heldout(env["models"], TASK)
    for name in shipped.WORLD_NAMES:
        module, side = shipped.load_world(env["models"], TASK, name, _specs())
        s = side["preset_settings"]
        got = evaluate(module, sample, np.arange(sample.episodes), s["batch_size"], s["bf16"])
        want = side["heldout"]["sample"]["metrics"]
        assert set(want) == set(got) and not shipped.figures_agree(got, want), (name, got, want)


def test_verify_command_passes_on_a_good_folder(env, capsys):
    assert main(["models", "verify", "--models", str(env["models"]), "--task", TASK]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in shipped.all_names()) and "FAILED" not in out


def _one_sentence(msg: str) -> None:
    assert "\n" not in msg and ". " not in msg.rstrip("."), msg


def test_tampered_weights_are_refused_with_one_sentence(copy, capsys):
    path = copy / TASK / "leapt_gru.safetensors"
    data = bytearray(path.read_bytes())
    data[-10] ^= 0xFF  # one weight byte
    path.write_bytes(bytes(data))
    with pytest.raises(shipped.ShippedModelError) as err:
        shipped.load_world(copy, TASK, "leapt_gru", _specs())
    msg = str(err.value)
    _one_sentence(msg)
    assert str(path) in msg and "sha256" in msg and "make models" in msg
    assert main(["models", "verify", "--models", str(copy), "--task", TASK]) == 2
    assert str(path) in capsys.readouterr().err


def test_edited_sidecar_is_refused(copy):
    side = copy / TASK / "baseline_d.json"
    s = json.loads(side.read_text())
    s["heldout"]["metrics"]["loss"] = 1.0  # a nicer figure
    side.write_text(json.dumps(s, indent=2))
    with pytest.raises(shipped.ShippedModelError, match="sidecar was edited") as err:
        shipped.load_world(copy, TASK, "baseline_d", _specs())
    _one_sentence(str(err.value))


def test_a_consistently_replaced_weights_file_still_fails_its_content_check(copy):
    """Swapping in another model's weights and fixing the sha256 in the sidecar is still caught
    (the sidecar's checksum in the weights header no longer matches)."""
    folder = copy / TASK
    shutil.copy(folder / "baseline_s.safetensors", folder / "leapt_gru.safetensors")
    s = json.loads((folder / "leapt_gru.json").read_text())
    s["weights"]["sha256"] = shipped.file_sha256(folder / "leapt_gru.safetensors")
    (folder / "leapt_gru.json").write_text(json.dumps(s))
    with pytest.raises(shipped.ShippedModelError, match="leapt_gru"):
        shipped.load_world(copy, TASK, "leapt_gru", _specs())


def test_changed_model_config_makes_them_stale_naming_make_models(env, monkeypatch):
    real = study.tasks.model_config
    _code_model_config(monkeypatch, lambda task: type(real(task))(**{**real(task).to_dict(), "hidden": 96,
                                                                     "channels": tuple(real(task).channels)}))
    with pytest.raises(shipped.ShippedModelError) as err:
        shipped.load_world(env["models"], TASK, "leapt_transformer", _specs())
    msg = str(err.value)
    _one_sentence(msg)
    assert "stale" in msg and "hidden" in msg and "make models" in msg
    assert f"leapt-study train --preset pilot --task {TASK}" in msg


def test_a_leapt_only_setting_leaves_the_baselines_and_d_chi_current(env, monkeypatch):
    real = study.tasks.model_config
    _code_model_config(monkeypatch, lambda task: replace(real(task), entropy_bonus=real(task).entropy_bonus + 1.0))
    for name in ("baseline_s", "baseline_d", "perspective"):
        shipped.load_world(env["models"], TASK, name, _specs())
    with pytest.raises(shipped.ShippedModelError, match=r"stale.*\['entropy_bonus'\]"):
        shipped.load_world(env["models"], TASK, "leapt_gru", _specs())


def test_a_setting_added_since_the_export_reads_as_its_default(env, tmp_path):
    assert model_config(TASK).prior_feat == ModelConfig().prior_feat  # the code's value is the default
    sidecar, tensors = shipped.read_model(env["models"], TASK, "leapt_gru")
    sidecar = {k: v for k, v in sidecar.items() if k not in ("format", "task", "name", "weights")}
    for value, current in ((None, True), (not ModelConfig().prior_feat, False)):
        config = {k: v for k, v in sidecar["config"].items() if k != "prior_feat"}  # as exported before the field
        if value is not None:
            config["prior_feat"] = value
        folder = tmp_path / str(value)
        shipped.write_model(folder, TASK, "leapt_gru", tensors, {**sidecar, "config": config})
        if current:
            shipped.load_world(folder, TASK, "leapt_gru", _specs())
        else:
            with pytest.raises(shipped.ShippedModelError, match=r"stale.*\['prior_feat'\]"):
                shipped.load_world(folder, TASK, "leapt_gru", _specs())


def test_changed_architecture_makes_them_stale(env, monkeypatch):
    real = shipped.build_module

    def grown(method, specs, cfg):
        module = real(method, specs, cfg)
        module.extra_head = torch.nn.Linear(4, 4)  # a code change that adds parameters
        return module

    monkeypatch.setattr(shipped, "build_module", grown)  # what the loader builds the shipped weights into
    with pytest.raises(shipped.ShippedModelError, match="architecture.*make models"):
        shipped.load_world(env["models"], TASK, "baseline_d", _specs())


def test_changed_modalities_make_them_stale(env):
    from leapt.spec import ModalitySpec

    specs = [ModalitySpec(s.name, s.kind, (s.shape[0] + 1,), s.role) if s.role == "pose" else s for s in _specs()]
    with pytest.raises(shipped.ShippedModelError, match="modalities.*make models"):
        shipped.load_world(env["models"], TASK, "perspective", specs)


def _one_task_protocol(tmp_path: Path) -> Path:
    text = SMOKE.read_text().replace('tasks = ["fetch_tool", "table_assembly"]', f'tasks = ["{TASK}"]')
    assert f'tasks = ["{TASK}"]' in text
    path = tmp_path / "one_task.toml"
    path.write_text(text)
    return path


def test_run_stops_before_any_participant_when_a_model_is_missing(copy, tmp_path, capsys):
    (copy / TASK / "leapt_gru.safetensors").unlink()
    out = tmp_path / "never"
    assert main(["run", str(_one_task_protocol(tmp_path)), "--out", str(out), "--models", str(copy)]) == 2
    err = capsys.readouterr().err.strip()
    assert not out.exists()
    assert len(err.splitlines()) == 1 and f"leapt-study train --preset pilot --task {TASK}" in err and "make models" in err


def test_run_refuses_a_protocol_preset_the_models_were_not_trained_with(env, tmp_path, capsys):
    proto = _one_task_protocol(tmp_path)
    proto.write_text(proto.read_text().replace('model_preset = "pilot"', 'model_preset = "paper"'))
    assert main(["run", str(proto), "--out", str(tmp_path / "never"), "--models", str(env["models"])]) == 2
    assert f"leapt-study train --preset paper --task {TASK}" in capsys.readouterr().err


def test_run_with_no_models_at_all_names_make_models(tmp_path, capsys):
    assert main(["run", str(_one_task_protocol(tmp_path)), "--out", str(tmp_path / "o"), "--models", str(tmp_path / "none")]) == 2
    assert "make models" in capsys.readouterr().err


def test_a_raw_training_folder_is_accepted_and_checked_the_same_way(env, monkeypatch):
    from study.trained.store import load_classifier, load_task_models

    models = load_task_models(TASK, ["leapt_gru"], _specs(), env["ckpt"], preset="pilot")
    assert set(models.models) == {"leapt_gru"} and models.perspective is not None
    assert load_classifier(TASK, "ego", env["ckpt"]).view == "ego"
    real = study.tasks.model_config
    _code_model_config(monkeypatch, lambda task: type(real(task))(**{**real(task).to_dict(), "s_dim": 8,
                                                                     "channels": tuple(real(task).channels)}))
    from study.errors import UserError

    with pytest.raises(UserError, match="stale.*s_dim.*leapt-study train --preset pilot"):
        load_task_models(TASK, ["leapt_gru"], _specs(), env["ckpt"], preset="pilot")


def test_evaluate_takes_world_models_from_another_folder(env, tmp_path):
    """`evaluate --world-models DIR`: the methods from DIR (here a raw folder with no d_chi and no
    classifiers, like one training seed's), d_chi and the classifiers from --models."""
    from study.evaluation.run import EvalConfig, evaluate

    worlds = tmp_path / "seed" / TASK
    worlds.mkdir(parents=True)
    shutil.copy(env["ckpt"] / TASK / "leapt_gru.pt", worlds)
    cfg = EvalConfig(tasks=(TASK,), methods=("leapt_gru",), episodes=1, particles=4, out=tmp_path / "out",
                     checkpoints=env["models"], world_models=worlds.parent, progress=False)
    meta = evaluate(cfg)["meta"]
    sums = meta["checkpoints_loaded"][TASK]["sha256"]
    raw = torch.load(worlds / "leapt_gru.pt", weights_only=True)["content_checksum"]
    assert sums["leapt_gru"] == raw  # the raw fp32 weights, not the shipped bf16 ones
    assert sums["leapt_gru"] != json.loads(shipped.sidecar_path(env["models"], TASK, "leapt_gru").read_text())["weights"]["content_checksum"]
    assert sums["perspective"] == json.loads(shipped.sidecar_path(env["models"], TASK, "perspective").read_text())["weights"]["content_checksum"]
    assert meta["world_models"] == str(worlds.parent)
    assert main(["evaluate", "--task", TASK, "--methods", "baseline_d", "--episodes", "1", "--no-progress",
                 "--models", str(env["models"]), "--world-models", str(worlds.parent),
                 "--out", str(tmp_path / "o2")]) == 2  # baseline_d is not in DIR: one sentence, not a traceback


def test_export_refuses_unfinished_or_missing_checkpoints(env, tmp_path):
    src = tmp_path / "checkpoints"
    shutil.copytree(env["ckpt"], src)
    shutil.copytree(env["root"] / "data", tmp_path / "data")
    (src / "classifiers" / f"{TASK}_ego.pt").unlink()
    with pytest.raises(shipped.ShippedModelError, match="classifiers train"):
        export_task(TASK, src, tmp_path / "out", log=None)
    ck = torch.load(src / TASK / "baseline_d.pt", weights_only=True)
    ck["finished"] = False
    torch.save(ck, src / TASK / "baseline_d.pt")
    with pytest.raises(shipped.ShippedModelError, match="has not finished"):
        export_task(TASK, src, tmp_path / "out", log=None)


def test_export_only_rewrites_the_named_models_and_keeps_the_rest(env, tmp_path):
    """`models export --only leapt_gru` writes LEAPT-GRU and leaves the other models' files as
    they were; the folder still verifies."""
    out = tmp_path / "models"
    shutil.copytree(env["models"], out)
    shutil.copytree(env["root"] / "data", tmp_path / "data")
    folder = out / TASK
    before = {p.name: p.stat().st_mtime_ns for p in folder.glob("*.json")}
    time.sleep(0.01)
    assert main(["models", "export", "--from", str(env["ckpt"]), "--out", str(out), "--task", TASK,
                 "--data", str(env["root"] / "data" / TASK), "--only", "leapt_gru"]) == 0
    after = {p.name: p.stat().st_mtime_ns for p in folder.glob("*.json")}
    assert after["leapt_gru.json"] != before["leapt_gru.json"]
    assert {k: v for k, v in after.items() if k != "leapt_gru.json"} == {k: v for k, v in before.items() if k != "leapt_gru.json"}
    assert main(["models", "verify", "--models", str(out), "--task", TASK]) == 0


def test_export_only_refuses_kept_models_of_another_dataset_or_an_unknown_name(env, tmp_path):
    out = tmp_path / "models"
    shutil.copytree(env["models"], out)
    side = out / TASK / "perspective.json"
    sidecar = json.loads(side.read_text())
    sidecar["dataset_checksum"] = "0" * 64
    side.write_text(json.dumps(sidecar))
    data = env["root"] / "data" / TASK
    with pytest.raises(shipped.ShippedModelError, match=r"perspective\.json: field `dataset_checksum`.*add it to --only"):
        export_task(TASK, env["ckpt"], out, data, log=None, only=("leapt_gru",))
    with pytest.raises(shipped.ShippedModelError, match="leapt_grue is not a shipped model"):
        export_task(TASK, env["ckpt"], out, data, log=None, only=("leapt_grue",))


# ---- the shipped set itself ---------------------------------------------------------------------
needs_pilot = pytest.mark.skipif(
    not PILOT.is_dir(),
    reason="models/pilot is absent: the shipped models have not been exported yet "
           "(`make models`, or `leapt-study models export` after training)")


@needs_pilot
def test_shipped_set_is_complete_and_within_40_mb():
    missing = [f"{t}/{n}" for t in TASK_NAMES for n in shipped.all_names()
               if not shipped.sidecar_path(PILOT, t, n).is_file() or not (PILOT / t / f"{n}.safetensors").is_file()]
    assert not missing, f"models/pilot lacks {missing}; run `make models`"
    assert shipped.folder_bytes(PILOT) <= shipped.SIZE_LIMIT_BYTES, f"{shipped.folder_bytes(PILOT) / 2**20:.1f} MiB"


@needs_pilot
@pytest.mark.parametrize("task", TASK_NAMES)
def test_shipped_models_are_current_for_this_code(task):
    """Fails, naming `make models`, when a code change (model config, modalities, network layout,
    leapt version, class names) makes the shipped models stale."""
    specs = _specs(task)
    for name in shipped.WORLD_NAMES:
        side = json.loads(shipped.sidecar_path(PILOT, task, name).read_text())
        assert config_read(name, side["config"]) == config_read(name, model_config(task).to_dict()), \
            f"{task}/{name}: sidecar config != model_config({task!r}); the shipped models are stale, run `make models`"
        try:
            shipped.load_world(PILOT, task, name, specs, preset="pilot")
        except shipped.ShippedModelError as err:
            pytest.fail(f"{err} (the shipped models are stale for this code: run `make models`)")
    for view in shipped.CLASSIFIER_VIEWS:
        try:
            shipped.load_classifier(PILOT, task, view)
        except shipped.ShippedModelError as err:
            pytest.fail(f"{err} (the shipped models are stale for this code: run `make models`)")


@needs_pilot
@pytest.mark.parametrize("task", TASK_NAMES)
def test_shipped_models_reproduce_their_heldout_figures(task):
    specs = _specs(task)
    sample = shipped.load_heldout(PILOT, task)
    assert 1 <= sample.episodes <= shipped.SAMPLE_EPISODES
    for name in shipped.WORLD_NAMES:
        module, side = shipped.load_world(PILOT, task, name, specs)
        assert sample.manifest["source_checksum"] == side["dataset_checksum"]
        assert sample.manifest["source_episodes"] == side["heldout"]["sample"]["episodes"]
        s = side["preset_settings"]
        got = evaluate(module, sample, np.arange(sample.episodes), s["batch_size"], s["bf16"])
        want = side["heldout"]["sample"]["metrics"]
        off = shipped.figures_agree(got, want)
        assert not off, f"{task}/{name}: held-out {off} = {[got.get(k) for k in off]}, sidecar {[want[k] for k in off]}; run `make models`"
        # and the bf16 weights stayed close to the trained fp32 ones on the same episodes
        assert not shipped.figures_agree(want, side["heldout"]["sample"]["metrics_float32"], shipped.BF16_RTOL)
    from study.commands.models import classifier_check

    for view in shipped.CLASSIFIER_VIEWS:
        clf = shipped.load_classifier(PILOT, task, view)
        acc, want = classifier_check(PILOT, task, view, clf)
        assert acc >= want - shipped.ACCURACY_TOLERANCE, f"{task}/{view}: accuracy {acc:.3f}, sidecar {want:.3f}; run `make models`"
