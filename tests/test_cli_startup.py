"""`leapt-study run` answers at once: a protocol's path, TOML and schema are refused before any
heavy import; the task names the parsers and the schema read without importing the tasks agree
with the registry; Ctrl-C during start-up or model loading says that nothing was written.
(The times themselves are bench/cli_startup.py's.)"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from study import registry
from study.cli import main

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "protocols" / "smoke.toml"
HEAVY = ("torch", "scipy", "rerun", "mujoco", "pandas", "statsmodels", "matplotlib")


def test_a_bad_protocol_is_refused_before_any_heavy_import(tmp_path):
    """A missing path, bad TOML and schema errors: exit 2 with the one sentence, in a process that
    never imported torch, SciPy, Rerun, MuJoCo, pandas or statsmodels."""
    cases = {"missing.toml": None, "toml.toml": "[study\n", "key.toml": '[study]\nid = "x"\nbogus = 1\n',
             "task.toml": SMOKE.read_text().replace('"table_assembly"]', '"tabel_assembly"]'),
             "participant.toml": SMOKE.read_text().replace("error_rate = 0.2", "error_rate = 1.5")}
    for name, text in cases.items():
        if text is not None:
            (tmp_path / name).write_text(text)
    code = ("import json, sys\nfrom study.cli import main\n"
            f"codes = [main(['run', p, '--out', {str(tmp_path / 'out')!r}]) for p in {[str(tmp_path / n) for n in cases]!r}]\n"
            f"print(json.dumps([codes, [m for m in {HEAVY!r} if m in sys.modules]]))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    codes, heavy = json.loads(proc.stdout.strip().splitlines()[-1])
    assert codes == [2] * len(cases) and heavy == [], proc.stderr
    said = proc.stderr.splitlines()
    assert len(said) == len(cases) and all(line.startswith("leapt-study run: error: ") for line in said)
    for needle in ("cannot read the protocol", "not valid TOML", "[study.bogus]", "[study.tasks] unknown task",
                   "[participants[1].params.error_rate]"):
        assert sum(needle in line for line in said) == 1, (needle, said)
    assert not (tmp_path / "out").exists()


def test_the_protocol_schema_module_imports_nothing_heavy():
    code = (f"import sys\nimport study.session.protocol.schema\nprint([m for m in {HEAVY!r} if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_the_task_names_read_from_source_are_the_registry():
    import study.tasks as tasks

    assert registry.REGISTRY == tasks.REGISTRY and registry.TASK_NAMES == tasks.TASK_NAMES
    declared = {name: registry.declares_study_task(entry) for name, entry in registry.REGISTRY.items()}
    assert None not in declared.values(), declared  # every project task's source says it exactly
    assert tuple(n for n, study_task in declared.items() if study_task) == tasks.study_task_names()
    assert registry.task_names() == tasks.task_names()  # the live registry, once imported


def test_ctrl_c_during_the_start_up_imports_says_nothing_was_written(tmp_path):
    """SIGINT while `run` imports its libraries (after the protocol passed its check): exit 130,
    one sentence saying nothing was written, and no --out folder."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-X", "importtime", "-m", "study.cli", "run", str(SMOKE), "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            # a test run in the background of a script inherits an ignored SIGINT,
                            # which Python keeps ignored: give the child the default, as at a terminal
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        seen = []
        for line in proc.stderr:  # `import time: self | cumulative | module`, as each import finishes
            seen.append(line)
            if line.rsplit("|", 1)[-1].strip().split(".")[0] in ("torch", "rerun", "scipy", "pandas"):
                proc.send_signal(signal.SIGINT)
                break
        rest = proc.communicate(timeout=300)[1]
    finally:
        proc.kill()
    said = [line for line in rest.splitlines() if line.startswith("leapt-study")]
    assert proc.returncode == 130, "".join(seen[-5:]) + rest[-2000:]
    assert said == ["leapt-study run: stopped by SIGINT before the session started: nothing was written; "
                    "run the same command again to start it"], rest[-2000:]
    assert not out.exists()


def test_ctrl_c_during_model_loading_says_nothing_was_written(tmp_path, monkeypatch, capsys):
    """The models are checked (and loaded) before the folder is touched: a Ctrl-C there leaves no
    folder and says so."""
    from study.session import folder

    def loading(protocol, checkpoints):
        raise KeyboardInterrupt

    monkeypatch.setattr(folder, "check_models", loading)
    out = tmp_path / "out"
    assert main(["run", str(SMOKE), "--out", str(out), "--no-report"]) == 130
    assert capsys.readouterr().err.splitlines()[-1] == (
        f"leapt-study run: stopped by SIGINT before the session started: nothing was written to {out}; "
        "run the same command again to start it")
    assert not out.exists()


@pytest.mark.parametrize("finished", [0, 1])
def test_ctrl_c_after_the_session_started_counts_what_was_kept(tmp_path, finished):
    from study.errors import Stopped
    from study.session.folder import clean_stop
    from study.session.protocol.load import load_protocol

    protocol = load_protocol(SMOKE)
    out = tmp_path / "out"
    (out / "parts").mkdir(parents=True)
    (out / "session.json").write_text("{}")
    for spec in protocol.participants[:finished]:
        (out / "parts" / f"{spec.id}.done").write_text("{}")
    with pytest.raises(Stopped) as stop, clean_stop(protocol, out):
        raise KeyboardInterrupt
    assert str(stop.value) == (f"stopped by SIGINT: {finished} of 2 participant(s) finished and kept in {out}; "
                               "run the same command again to resume")
    assert stop.value.exit_code == 130
