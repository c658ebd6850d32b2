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
