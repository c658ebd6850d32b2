"""`leapt-study train` on tiny inputs: it trains and resumes, and bad input is one clear sentence."""

import pytest
import torch
from synthetic import make_dataset

from leapt.dataset_io import save_dataset
from study.cli import main


@pytest.fixture(autouse=True)
def _threads():
    torch.set_num_threads(1)


@pytest.fixture
def data(tmp_path):
    ds = make_dataset(episodes=3, T=2, size=32, seed=0)
    ds.manifest["task"] = "fetch_tool"
    return save_dataset(ds, tmp_path / "data")


def test_train_command_writes_checkpoint(data, tmp_path, capsys):
    out = tmp_path / "ck"
    args = ["train", "--task", "fetch_tool", "--method", "baseline_d", "--data", str(data), "--out", str(out), "--epochs", "1"]
    assert main(args) == 0
    assert (out / "baseline_d.pt").is_file()
    assert "baseline_d: 1 steps, trained in" in capsys.readouterr().out
    assert main(args) == 0  # finished run: loaded, not retrained
    assert "baseline_d: 1 steps, already trained" in capsys.readouterr().out


def test_dataset_of_another_task(data, tmp_path, capsys):
    rc = main(["train", "--task", "table_assembly", "--data", str(data), "--out", str(tmp_path / "ck"), "--epochs", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "dataset is for task 'fetch_tool', not 'table_assembly'" in err and str(data) in err


def test_missing_dataset_folder(tmp_path, capsys):
    rc = main(["train", "--task", "fetch_tool", "--data", str(tmp_path / "nope"), "--epochs", "1"])
    assert rc == 2 and "no such dataset folder" in capsys.readouterr().err


def test_checkpoint_from_another_method_in_the_way(data, tmp_path, capsys):
    out = tmp_path / "ck"
    assert main(["train", "--task", "fetch_tool", "--method", "baseline_d", "--data", str(data), "--out", str(out), "--epochs", "1"]) == 0
    (out / "baseline_s.pt").write_bytes((out / "baseline_d.pt").read_bytes()[:100])
    rc = main(["train", "--task", "fetch_tool", "--method", "baseline_s", "--data", str(data), "--out", str(out), "--epochs", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "baseline_s.pt: truncated or corrupt checkpoint" in err


def test_leapt_training_without_classifiers_says_the_reseed_rule_is_off(data, tmp_path, capsys):
    """No world classifier where the rule looks: a warning before training names the folder and
    --classifiers (the rule silently not firing left a collapsed codebook unnoticed once)."""
    elsewhere = tmp_path / "clfs"
    elsewhere.mkdir()
    args = ["train", "--task", "fetch_tool", "--method", "leapt_gru", "--data", str(data), "--epochs", "1"]
    assert main([*args, "--out", str(tmp_path / "ck")]) == 0
    err = capsys.readouterr().err
    assert "re-seed rule is off" in err and str(tmp_path / "classifiers") in err and "--classifiers" in err
    assert main([*args, "--out", str(tmp_path / "ck2"), "--classifiers", str(elsewhere)]) == 0
    err = capsys.readouterr().err
    assert "re-seed rule is off" in err and str(elsewhere) in err
    assert main([*args, "--out", str(tmp_path / "ck3"), "--classifiers", str(tmp_path / "none")]) == 2
    assert "--classifiers" in capsys.readouterr().err


def test_baseline_training_needs_no_classifiers_for_the_rule(data, tmp_path, capsys):
    args = ["train", "--task", "fetch_tool", "--method", "baseline_d", "--data", str(data), "--epochs", "1"]
    assert main([*args, "--out", str(tmp_path / "ck")]) == 0
    assert "re-seed rule" not in capsys.readouterr().err
