"""Every worker runs the protocol the parent validated: a process-pool worker gets the `Protocol`
object in its `study.session.levels.Job` (as a Ray worker gets it from the object store,
test_ray_executor.py) and never reads the protocol file again."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import pandas as pd
import pytest

from study.session import levels
from study.session.protocol.load import load_protocol
from study.session.runner import run_study

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "protocols" / "smoke.toml"
MODELS = ROOT / "models" / "pilot"  # the shipped models


@pytest.mark.parametrize("path", sorted((ROOT / "protocols").glob("*.toml")), ids=lambda p: p.stem)
def test_a_job_carries_the_validated_protocol_through_pickle(path, tmp_path):
    """What the pool sends its workers (spawned processes: every Job is pickled)."""
    protocol = load_protocol(path)
    job = levels.Job(protocol, str(tmp_path), len(protocol.participants) - 1, str(MODELS))
    back = pickle.loads(pickle.dumps(job))
    assert back == job and back.protocol == protocol


def test_pool_workers_run_the_validated_protocol_without_its_file(tmp_path):
    """The protocol file is gone once validated: a worker that read it again would stop with
    "cannot read the protocol"; the pool run completes with the validated contents instead."""
    path = tmp_path / "smoke.toml"
    shutil.copy(SMOKE, path)
    protocol = load_protocol(path)
    path.unlink()
    out = run_study(protocol, tmp_path / "out", jobs=2, report=False, checkpoints=MODELS)
    timing = json.loads((out / "timing.json").read_text())
    assert (timing["executor"], timing["jobs"], timing["participants_run"]) == ("local", 2, 2)  # the pool ran both
    assert json.loads((out / "session.json").read_text())["protocol_sha256"] == protocol.sha256
    df = pd.read_csv(out / "results.csv")
    assert list(dict.fromkeys(df.participant)) == [s.id for s in protocol.participants]
    assert set(df.task) == set(protocol.tasks) and set(df.method) == set(protocol.methods)
