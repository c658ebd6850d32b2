"""Files the loaders read (training checkpoints, dataset manifests, classifier checkpoints, shipped
sidecars) and the output targets of `evaluate`, `train`, `classifiers train`, `tasks preview` and
`models export`: a bad or occupied one exits 2 with one sentence naming the file and the fix, and
nothing is changed: no command overwrites a file it did not create (docs/RELIABILITY.md,
"Input kinds")."""

from __future__ import annotations

import json
import os
import pickle

import pytest
import torch
from reliability_env import one_sentence, refused
from torch import nn

import leapt
from leapt.dataset_io import DatasetError, load_dataset, save_dataset
from leapt.train import CheckpointError, read_checkpoint, save_checkpoint
from study.cli import main
from study.errors import UserError
from study.instrument.classifiers import (
    FORMAT_VERSION,
    Classifier,
    SmallCNN,
    checkpoint_path,
    load_stored_classifier,
)
from study.trained import shipped
from study.trained.export import check_export_targets

TASK = "fetch_tool"


class _Payload:
    """A pickle that would run a shell command (touch a marker file) when loaded unsafely."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _ck(**fields):
    """A checkpoint dict of the right format and version (what the field checks see first)."""
    return {"format": 1, "leapt_version": leapt.__version__, **fields}


def _tensors():
    return {"w": torch.zeros(2)}


# ---- training checkpoints -------------------------------------------------------------------------
# (case, writes the bad checkpoint at `path`, words of the sentence)
CHECKPOINTS = [
    ("state_dict an int", lambda p: torch.save(_ck(state_dict=3), p), "field `state_dict` is an int"),
    ("state_dict a list", lambda p: torch.save(_ck(state_dict=[torch.zeros(2)]), p), "field `state_dict` is a list"),
    ("state_dict of numbers", lambda p: torch.save(_ck(state_dict={"w": 1.0}), p), "field `state_dict`"),
    ("state_dict None", lambda p: torch.save(_ck(state_dict=None), p), "field `state_dict`"),
    ("the file a list", lambda p: torch.save([1, 2], p), "holds a list"),
    ("the file an int", lambda p: torch.save(7, p), "holds an int"),
    ("no state_dict", lambda p: torch.save({"format": 1}, p), "without field `state_dict`"),
    ("specs an int", lambda p: torch.save(_ck(state_dict=_tensors(), specs=5), p), "field `specs` is an int"),
    ("specs of ints", lambda p: torch.save(_ck(state_dict=_tensors(), specs=[5]), p), "field `specs[0]`"),
    ("config a list", lambda p: torch.save(_ck(state_dict=_tensors(), config=[1]), p), "field `config` is a list"),
    ("torch_rng a string", lambda p: torch.save(_ck(state_dict=_tensors(), torch_rng="x"), p), "field `torch_rng`"),
    ("malicious torch.save", lambda p: torch.save({"state_dict": _Payload(p.parent / "PWNED")}, p),
     "refused: not a plain tensor checkpoint"),
    ("malicious raw pickle", lambda p: p.write_bytes(pickle.dumps(_Payload(p.parent / "PWNED"), protocol=2)),
     "refused: not a plain tensor checkpoint"),
    ("code pickle, protocol 4", lambda p: p.write_bytes(pickle.dumps(_Payload(p.parent / "PWNED"), protocol=4)),
     "refused: not a plain tensor checkpoint"),
    ("truncated", lambda p: (torch.save(_ck(state_dict=_tensors()), p), p.write_bytes(p.read_bytes()[:90])),
     "truncated or corrupt"),
    ("empty file", lambda p: p.write_bytes(b""), "truncated or corrupt"),
    ("a text file", lambda p: p.write_text("my notes\n"), "not a checkpoint file"),
]


@pytest.mark.parametrize("case, write, words", CHECKPOINTS, ids=[c[0] for c in CHECKPOINTS])
def test_bad_checkpoint_is_one_sentence(tmp_path, capsys, case, write, words):
    path = tmp_path / "ck" / "leapt_gru.pt"
    path.parent.mkdir()
    write(path)
    with pytest.raises(CheckpointError) as err:
        read_checkpoint(path)
    msg = str(err.value)
    assert str(path) in msg and words in msg and "\n" not in msg, msg
    assert "retrain" in msg
    if case.startswith("malicious"):
        assert "truncated" not in msg and "GLOBAL" in msg
    # through the CLI: `train` reads an existing checkpoint in --out before any work
    argv = ["train", "--task", TASK, "--method", "leapt_gru", "--data", str(tmp_path / "none"), "--out", str(path.parent)]
    refused(tmp_path, argv, capsys, str(path), words, "delete it")
    assert not (tmp_path / "ck" / "PWNED").exists()


@pytest.mark.parametrize("case", ["state_dict an int", "malicious torch.save", "specs of ints"])
def test_bad_checkpoint_through_evaluate(tmp_path, capsys, case):
    write, words = next((w, s) for c, w, s in CHECKPOINTS if c == case)
    path = tmp_path / "models" / TASK / "leapt_gru.pt"
    path.parent.mkdir(parents=True)
    write(path)
    argv = ["evaluate", "--task", TASK, "--methods", "leapt_gru", "--episodes", "1", "--particles", "1",
            "--models", str(tmp_path / "models"), "--out", str(tmp_path / "ev"), "--no-progress"]
    assert main(argv) == 2
    one_sentence(capsys.readouterr().err, str(path), words, "leapt-study train")
    assert not (tmp_path / "models" / TASK / "PWNED").exists()


def test_a_real_checkpoint_still_reads(tmp_path):
    meta = {"task": TASK, "method": "leapt_gru", "specs": [{"name": "x", "kind": "vector", "shape": [2], "role": "ego"}],
            "config": {}, "preset": {"name": "pilot"}, "val_episodes": [0]}
    extra = {"epoch": 1, "step": 3, "finished": True, "history": [], "torch_rng": torch.get_rng_state(),
             "batch_rng": {"state": 1}}
    module = nn.Linear(2, 2)
    path = save_checkpoint(tmp_path / "leapt_gru.pt", module, meta, torch.optim.Adam(module.parameters()), extra)
    ck = read_checkpoint(path, TASK, "leapt_gru")
    assert torch.equal(ck["state_dict"]["weight"], module.weight.detach())


# ---- dataset manifests ------------------------------------------------------------------------------
# (case, manifest bytes, words)
MANIFESTS = [
    ("no modalities", json.dumps({"format_version": 1}).encode(), "field `modalities` is missing"),
    ("a JSON list", b"[1, 2, 3]", "is a JSON list"),
    ("a JSON string", b'"manifest"', "is a JSON str"),
    ("not UTF-8", b'{"format_version": 1, "task": "fetch_t\xf6\xf6l"}', "not UTF-8"),
    ("UTF-16", json.dumps({"format_version": 1}).encode("utf-16"), "not UTF-8"),
    ("modalities an int", json.dumps({"format_version": 1, "modalities": 3}).encode(), "field `modalities` is int"),
    ("modalities empty", json.dumps({"format_version": 1, "modalities": []}).encode(), "field `modalities`"),
    ("a modality an int", json.dumps({"format_version": 1, "modalities": [3]}).encode(), "field `modalities[0]`"),
    ("a modality without role", json.dumps({"format_version": 1, "modalities": [
        {"name": "x", "kind": "vector", "shape": [2]}]}).encode(), "field `modalities[0]`"),
    ("a modality without kind", json.dumps({"format_version": 1, "modalities": [
        {"name": "x", "shape": [2], "role": "ego"}]}).encode(), "lacks 'kind'"),
    ("a shape of text", json.dumps({"format_version": 1, "modalities": [
        {"name": "x", "kind": "vector", "shape": "2", "role": "ego"}]}).encode(), "field `modalities[0]`"),
]


@pytest.mark.parametrize("case, raw, words", MANIFESTS, ids=[m[0] for m in MANIFESTS])
def test_bad_manifest_is_one_sentence(tmp_path, capsys, case, raw, words):
    data = tmp_path / "data"
    data.mkdir()
    (data / "manifest.json").write_bytes(raw)
    (data / "data.npz").write_bytes(b"")
    with pytest.raises(DatasetError) as err:
        load_dataset(data)
    msg = str(err.value)
    assert str(data / "manifest.json") in msg and words in msg and "leapt-study collect" in msg and "\n" not in msg, msg
    argv = ["train", "--task", TASK, "--method", "leapt_gru", "--data", str(data), "--out", str(tmp_path / "ck")]
    refused(tmp_path, argv, capsys, "manifest.json", words, "leapt-study collect")
    assert not (tmp_path / "ck").exists()


def test_a_real_dataset_still_loads(tmp_path):
    from synthetic import make_dataset

    ds = make_dataset(episodes=2, T=2, size=8)
    back = load_dataset(save_dataset(ds, tmp_path / "d"))
    assert [s.name for s in back.specs] == [s.name for s in ds.specs] and back.episodes == 2


# ---- classifier checkpoints ---------------------------------------------------------------------------
def _classifier(classes=("a", "b")):
    return Classifier(TASK, "world", list(classes), SmallCNN(len(classes)), 0.5, 4, 2, 0)


def _clf_fields(**changes):
    ck = {"format": FORMAT_VERSION, "task": TASK, "view": "world", "classes": ["a", "b"], "accuracy": 0.5, "n_train": 1,
          "n_test": 1, "seed": 0, "state_dict": {}, "checksum": ""}
    ck.update(changes)
    return {k: v for k, v in ck.items() if v is not ...}


CLASSIFIERS = [
    ("a list", lambda p: torch.save([1, 2, 3], p), "holds a list"),
    ("an int", lambda p: torch.save(3, p), "holds an int"),
    ("no state_dict", lambda p: torch.save(_clf_fields(state_dict=...), p), "field `state_dict` is missing"),
    ("state_dict a list", lambda p: torch.save(_clf_fields(state_dict=[1]), p), "field `state_dict` is a list"),
    ("classes an int", lambda p: torch.save(_clf_fields(classes=2), p), "field `classes` is an int"),
    ("classes of ints", lambda p: torch.save(_clf_fields(classes=[1, 2]), p), "`classes` holds values"),
    ("accuracy text", lambda p: torch.save(_clf_fields(accuracy="high"), p), "field `accuracy` is a str"),
    ("malicious", lambda p: torch.save({"format": FORMAT_VERSION, "state_dict": _Payload(p.parent / "PWNED")}, p),
     "refused: not a plain tensor checkpoint"),
    ("truncated", lambda p: (_classifier().save(p), p.write_bytes(p.read_bytes()[:200])), "truncated or corrupt"),
]


@pytest.mark.parametrize("case, write, words", CLASSIFIERS, ids=[c[0] for c in CLASSIFIERS])
def test_bad_classifier_is_one_sentence(tmp_path, capsys, case, write, words):
    root = tmp_path / "clf"
    root.mkdir()
    path = checkpoint_path(TASK, "world", root)
    write(path)
    with pytest.raises(ValueError) as err:
        Classifier.load(path)
    assert str(path) in str(err.value) and words in str(err.value) and "\n" not in str(err.value), str(err.value)
    with pytest.raises(ValueError) as err:  # what `evaluate` / `run` use on a raw folder
        load_stored_classifier(TASK, "world", root)
    assert "leapt-study classifiers train" in str(err.value)
    refused(tmp_path, ["classifiers", "train", "--task", TASK, "--out", str(root), "--quiet"], capsys,
            str(path), words, "nothing was changed")
    assert not (root / "PWNED").exists()


def test_a_real_classifier_still_loads(tmp_path):
    clf = _classifier()
    back = Classifier.load(clf.save(tmp_path / "c.pt"))
    assert back.classes == ["a", "b"] and back.n_train == 4
    for k, v in clf.model.state_dict().items():
        assert torch.equal(back.model.state_dict()[k], v)


# ---- shipped models (safetensors + JSON sidecar), through `models verify` --------------------------------
def _shipped_folder(t):
    from synthetic import make_dataset

    save_dataset(make_dataset(episodes=1, T=2, size=8), t / "m" / TASK / shipped.HELDOUT_DIR)
    return t / "m" / TASK


def _world_sidecar(**changes):
    """A signed sidecar of the code's current model, with `changes` (None removes a field)."""
    from study.tasks import model_config

    side = {"kind": "world_model", "method": "leapt_transformer", "preset": "pilot", "preset_settings": {},
            "config": model_config(TASK).to_dict(), "specs": [], "leapt_version": leapt.__version__,
            "heldout": {"sample": {"metrics": {}}}}
    side.update(changes)
    return {k: v for k, v in side.items() if v is not None}


def _raw_sidecar(raw):
    def make(t):
        folder = _shipped_folder(t)
        (folder / "leapt_transformer.safetensors").write_bytes(b"weights")
        (folder / "leapt_transformer.json").write_bytes(raw)
        return folder / "leapt_transformer.json"

    return make


def _signed(**changes):
    def make(t):
        _shipped_folder(t)
        return shipped.write_model(t / "m", TASK, "leapt_transformer", _tensors(), _world_sidecar(**changes))

    return make


def _weights_field(value):
    def make(t):
        path = _signed()(t)
        side = json.loads(path.read_text())
        side["weights"] = value
        path.write_text(json.dumps(side))
        return path

    return make


SIDECARS = [
    ("sidecar a list", _raw_sidecar(b"[1, 2]"), "a JSON list, not a sidecar object"),
    ("sidecar a number", _raw_sidecar(b"3"), "a JSON int"),
    ("sidecar not UTF-8", _raw_sidecar(b'{"format": "leapt-shipped/1", "t\xe4sk": 1}'), "not UTF-8"),
    ("sidecar without weights", _raw_sidecar(json.dumps({"format": shipped.FORMAT, "task": TASK,
                                                         "name": "leapt_transformer"}).encode()),
     "field `weights` is missing"),
    ("weights a list", _weights_field([1]), "field `weights` is a list"),
    ("signed, specs of ints", _signed(specs=[3]), "field `specs`"),
    ("signed, config a list", _signed(config=[1]), "field `config` is a list"),
    ("signed, no held-out figures", _signed(heldout=None), "field `heldout.sample.metrics` is missing"),
    ("signed, preset_settings text", _signed(preset_settings="fast"), "field `preset_settings` is a str"),
]


@pytest.mark.parametrize("case, make, words", SIDECARS, ids=[c[0] for c in SIDECARS])
def test_bad_sidecar_is_one_sentence(tmp_path, capsys, case, make, words):
    side = make(tmp_path)
    refused(tmp_path, ["models", "verify", "--models", str(tmp_path / "m"), "--task", TASK], capsys,
            str(side), words, "make models")


@pytest.mark.parametrize("changes, words", [({"heldout": [1]}, "field `heldout.accuracy` is missing"),
                                            ({"n_train": "4"}, "field `n_train` is a str"),
                                            ({"train_seed": None}, "field `train_seed` is missing")])
def test_bad_classifier_sidecar_is_one_sentence(tmp_path, changes, words):
    from study.tasks import task_class

    classes = list(task_class(TASK).label_classes)
    model = SmallCNN(len(classes))
    side = {"kind": "classifier", "view": "world", "classes": classes, "train_seed": 0, "n_train": 4,
            "architecture": shipped.architecture(model.state_dict()),
            "heldout": {"accuracy": 0.9, "renders": 2, "render_seed": 10_000}}
    side.update(changes)
    side = {k: v for k, v in side.items() if v is not None}
    path = shipped.write_model(tmp_path, TASK, "classifier_world", model.state_dict(), side)
    with pytest.raises(UserError) as err:  # a UserError: the CLI exits 2 with it
        shipped.load_classifier(tmp_path, TASK, "world")
    assert str(path) in str(err.value) and words in str(err.value) and "make models" in str(err.value)
    side.update(heldout={"accuracy": 0.9, "renders": 2, "render_seed": 10_000}, n_train=4, train_seed=0)
    shipped.write_model(tmp_path, TASK, "classifier_world", model.state_dict(), side)
    assert shipped.load_classifier(tmp_path, TASK, "world").n_train == 4  # the same file, fixed, loads


# ---- output targets -----------------------------------------------------------------------------------
def _foreign(path, data=b"my own file\n"):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)


def _evaluate(t, *extra):
    return ["evaluate", "--task", TASK, "--episodes", "1", "--models", str(t / "none"), "--no-progress", *extra]


def _train(t, *extra):
    return ["train", "--task", TASK, "--method", "leapt_gru", "--data", str(t / "none"), *extra]


def _export(t, out):
    (t / "src").mkdir(exist_ok=True)
    return ["models", "export", "--from", str(t / "src"), "--task", TASK, "--out", str(out)]


def _out_file(t):
    _foreign(t / "f")
    return t / "f"


OUTPUTS = [
    ("evaluate --out onto a file", lambda t: _evaluate(t, "--out", str(_out_file(t))), "f", "is a file"),
    ("evaluate --figures onto a file", lambda t: _evaluate(t, "--out", str(t / "o"), "--figures", str(_out_file(t))),
     "--figures", "is a file"),
    ("evaluate over a foreign results.csv", lambda t: (_foreign(t / "o" / "results.csv", b"a,b\n1,2\n"),
                                                       _evaluate(t, "--out", str(t / "o")))[1], "results.csv", "--force"),
    ("evaluate over a foreign meta.json", lambda t: (_foreign(t / "o" / "meta.json", b'{"mine": 1}'),
                                                     _evaluate(t, "--out", str(t / "o")))[1], "meta.json", "--force"),
    ("evaluate over a foreign summary.md", lambda t: (_foreign(t / "o" / "summary.md"),
                                                      _evaluate(t, "--out", str(t / "o")))[1], "summary.md", "exists"),
    ("evaluate over a foreign figure", lambda t: (_foreign(t / "img" / "results_kl.png"),
                                                  _evaluate(t, "--out", str(t / "o"), "--figures", str(t / "img")))[1],
     "results_kl.png", "--force"),
    ("train --out onto a file", lambda t: _train(t, "--out", str(_out_file(t))), "f", "is a file"),
    ("train --out below a file", lambda t: _train(t, "--out", str(_out_file(t) / "ck")), "f", "is a file"),
    ("train --no-resume over a foreign .pt", lambda t: (_foreign(t / "ck" / "leapt_gru.pt"),
                                                        _train(t, "--out", str(t / "ck"), "--no-resume"))[1],
     "leapt_gru.pt", "delete it"),
    ("train over a foreign checks.json", lambda t: (_foreign(t / "ck" / "checks.json", b"[]"),
                                                    _train(t, "--out", str(t / "ck")))[1], "checks.json", "not written by"),
    ("classifiers --out below a file", lambda t: ["classifiers", "train", "--task", TASK, "--out", str(_out_file(t) / "c")],
     "f", "is a file"),
    ("classifiers over a foreign .pt", lambda t: (_foreign(t / "c" / f"{TASK}_ego.pt"),
                                                  ["classifiers", "train", "--task", TASK, "--out", str(t / "c")])[1],
     f"{TASK}_ego.pt", "not a classifier"),
    ("preview over an existing file", lambda t: (_foreign(t / "p.png", b"\x89PNG my picture"),
                                                 ["tasks", "preview", "--task", TASK, "--out", str(t / "p.png")])[1],
     "p.png", "--force"),
    ("preview --out a folder", lambda t: (t / "p.png").mkdir() or ["tasks", "preview", "--task", TASK, "--out", str(t / "p.png")],
     "p.png", "is a folder"),
    ("preview --task all --out a file", lambda t: ["tasks", "preview", "--task", "all", "--out", str(_out_file(t))],
     "f", "is a file"),
    ("preview --task all over a file", lambda t: (_foreign(t / "d" / f"preview_{TASK}.png"),
                                                  ["tasks", "preview", "--task", "all", "--out", str(t / "d")])[1],
     f"preview_{TASK}.png", "--force"),
    ("export --out onto a file", lambda t: _export(t, _out_file(t)), "f", "is a file"),
    ("export over a foreign sidecar", lambda t: (_foreign(t / "m" / TASK / "leapt_gru.json", b'{"mine": 1}'),
                                                 _export(t, t / "m"))[1], "leapt_gru.json", "not written by"),
    ("export over foreign weights", lambda t: (_foreign(t / "m" / TASK / "baseline_s.safetensors"),
                                               _export(t, t / "m"))[1], "baseline_s.safetensors", "not written by"),
    ("export over a foreign held-out folder", lambda t: (_foreign(t / "m" / TASK / "heldout" / "manifest.json", b"{}"),
                                                         _export(t, t / "m"))[1], "manifest.json", "not written by"),
    ("export with heldout a file", lambda t: (_foreign(t / "m" / TASK / "heldout"), _export(t, t / "m"))[1],
     "heldout", "is a file"),
]


@pytest.mark.parametrize("case, make, named, words", OUTPUTS, ids=[c[0] for c in OUTPUTS])
def test_output_refused_and_nothing_changed(tmp_path, capsys, case, make, named, words):
    refused(tmp_path, make(tmp_path), capsys, named, words)


def test_outputs_of_our_own_are_accepted(tmp_path):
    """What an earlier run wrote is rewritten: evaluate's files, a real checkpoint and checks.json,
    an export's sidecars, weights and held-out folder (the checks only, no work)."""
    from synthetic import make_dataset

    from study.commands.evaluate import check_outputs
    from study.commands.train import check_out
    from study.evaluation.run import FIELDS
    from study.trained.checks import write_checks

    out, img = tmp_path / "o", tmp_path / "img"
    _foreign(out / "results.csv", (",".join(FIELDS) + "\n").encode())
    _foreign(out / "summary.md")
    _foreign(img / "results_kl.png", b"\x89PNG")
    meta = {"tasks": [TASK], "methods": [], "particles": 1, "eps": 1e-3, "figures": [str(img / "results_kl.png")]}
    _foreign(out / "meta.json", json.dumps(meta).encode())
    check_outputs(out, img)
    _foreign(tmp_path / "other" / "results_kl.png", b"\x89PNG")
    with pytest.raises(UserError):  # the same figure elsewhere: our meta.json does not list it
        check_outputs(out, tmp_path / "other")
    check_outputs(out, tmp_path / "other", force=True)

    ck = tmp_path / "ck"
    save_checkpoint(ck / "leapt_gru.pt", nn.Linear(2, 2), {"task": TASK, "method": "leapt_gru"})
    write_checks([], ck / "checks.json")
    check_out(ck, ["leapt_gru"])

    shipped.write_model(tmp_path / "m", TASK, "leapt_gru", _tensors(), {"kind": "world_model"})
    save_dataset(make_dataset(episodes=1, T=2, size=8), tmp_path / "m" / TASK / shipped.HELDOUT_DIR)
    with pytest.raises(UserError):  # a held-out folder without the export's fields is not ours
        check_export_targets(tmp_path / "m", TASK)
    ds = make_dataset(episodes=1, T=2, size=8)
    ds.manifest["source_checksum"] = "x"
    save_dataset(ds, tmp_path / "m" / TASK / shipped.HELDOUT_DIR)
    check_export_targets(tmp_path / "m", TASK)
