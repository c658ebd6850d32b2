"""Datasets round-trip exactly and refuse corrupt or mismatched files with a clear message."""

import json

import numpy as np
import pytest

from leapt.dataset_io import DatasetError, load_dataset, save_dataset
from study.collect import collect_arrays
from study.tasks import TASK_NAMES


@pytest.fixture(scope="module")
def small():
    return {name: collect_arrays(name, episodes=3, seed=5, progress=False) for name in TASK_NAMES}


@pytest.mark.parametrize("name", TASK_NAMES)
def test_written_and_read_back_identical(small, tmp_path, name):
    ds = small[name]
    save_dataset(ds, tmp_path / name)
    back = load_dataset(tmp_path / name)
    assert back.specs == ds.specs
    assert set(back.arrays) == set(ds.arrays)
    for k, v in ds.arrays.items():
        assert back.arrays[k].dtype == v.dtype
        np.testing.assert_array_equal(back.arrays[k], v)
    assert back.manifest["task"] == name and back.manifest["episodes"] == 3
    assert back.manifest["seed"] == 5 and "code_version" in back.manifest


def test_shapes_follow_the_modality_specs(small):
    ds = small["table_assembly"]
    assert ds.arrays["robot_image"].shape == (3, 10, 64, 64, 3)
    assert ds.arrays["robot_image"].dtype == np.uint8
    assert ds.arrays["message"].shape == (3, 10, 9)
    np.testing.assert_allclose(ds.arrays["robot_belief"].sum(-1), 1.0, rtol=1e-6)


def test_tampered_arrays_fail_the_checksum(small, tmp_path):
    ds = small["false_belief"]
    save_dataset(ds, tmp_path / "fb")
    arrays = dict(np.load(tmp_path / "fb" / "data.npz"))
    arrays["robot_image"][0, 0, 0, 0, 0] ^= 1
    np.savez_compressed(tmp_path / "fb" / "data.npz", **arrays)
    with pytest.raises(DatasetError, match="checksum does not match"):
        load_dataset(tmp_path / "fb")


def test_truncated_file_is_named(small, tmp_path):
    save_dataset(small["false_belief"], tmp_path / "fb")
    path = tmp_path / "fb" / "data.npz"
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(DatasetError, match=r"data\.npz: cannot read arrays"):
        load_dataset(tmp_path / "fb")


def test_manifest_modalities_must_match_arrays(small, tmp_path):
    save_dataset(small["fetch_tool"], tmp_path / "ft")
    mpath = tmp_path / "ft" / "manifest.json"
    manifest = json.loads(mpath.read_text())
    manifest["modalities"][0]["shape"] = [32, 32, 3]
    mpath.write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match="robot_image.*expected"):
        load_dataset(tmp_path / "ft")


def test_missing_folder_says_how_to_make_it(tmp_path):
    with pytest.raises(DatasetError, match="leapt-study collect"):
        load_dataset(tmp_path / "nothing-here")


def test_collect_command_writes_a_loadable_dataset(tmp_path):
    from study.cli import main

    assert main(["collect", "--task", "false_belief", "--episodes", "2", "--seed", "1", "--out", str(tmp_path / "d")]) == 0
    assert load_dataset(tmp_path / "d").episodes == 2
    assert main(["collect", "--task", "false_belief", "--episodes", "0", "--out", str(tmp_path / "e")]) == 2
