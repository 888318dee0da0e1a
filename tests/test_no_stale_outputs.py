"""Results are never stale or partial: batch run ids follow the FMUs' and the policy's content, a summary row
is only trusted with a complete trace of that run inside the batch folder, a failed command never destroys
the file it would have replaced, and a full disk (RLIMIT_FSIZE here, so no privileges are needed) stops a
batch with one clear line and keeps the rows already finished."""
from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import zipfile
from importlib.metadata import version
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, partner_scenario

from seaair import cli
from seaair.batch import expand, policy_hash, read_summary, run_batch
from seaair.orchestrator.fmu import file_sha256
from seaair.orchestrator.trace import TraceWriter, read_trace

# A 10 s run's trace is ~45 kB, a 400 s one ~130 kB, the largest file an FMU unpacks ~46 kB, a summary a few kB.
FSIZE_LIMIT = 80_000


@pytest.fixture
def partner_copy(tmp_path, partner_usv_fmu) -> Path:
    copy = tmp_path / "fmus" / "PartnerUSV.fmu"
    copy.parent.mkdir()
    shutil.copy(partner_usv_fmu, copy)
    return copy


def batch(scenario: Path, out: Path, **kwargs: Any):
    return run_batch(scenario, out=out, progress=True, report=False, workers=1, **kwargs)


def limited(limit: int = FSIZE_LIMIT) -> None:
    """preexec_fn: files this process (and its children) write may not grow past `limit` bytes; a write past
    it fails with EFBIG, as on a full disk, instead of SIGXFSZ killing the process."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


def run_limited(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=180,
                          preexec_fn=limited)


def partials(folder: Path) -> list[Path]:
    return sorted(folder.rglob(".*partial-*")) + sorted(folder.rglob(".*.tmp"))


# ---- run ids follow content --------------------------------------------------------------------------------


def test_a_rebuilt_fmu_makes_the_batch_run_again(tmp_path, partner_copy, capsys):
    scenario, out = partner_scenario(tmp_path, partner_copy, name="partner-stale"), tmp_path / "out"
    first = batch(scenario, out, seeds=range(2))
    assert [r["status"] for r in first.rows] == ["ok", "ok"]
    again = batch(scenario, out, seeds=range(2))
    assert again.skipped == 2 and "2 of 2 runs already finished" in capsys.readouterr().out
    # "rebuild" the FMU: other bytes (a zip comment), same model
    with zipfile.ZipFile(partner_copy, "a") as z:
        z.comment = b"rebuilt"
    rebuilt = batch(scenario, out, seeds=range(2))
    assert "already finished" not in capsys.readouterr().out
    assert rebuilt.skipped == 0 and [r["status"] for r in rebuilt.rows] == ["ok", "ok"]
    assert not {r["id"] for r in rebuilt.rows} & {r["id"] for r in first.rows}
    for row in rebuilt.rows:  # the new traces record the new FMU
        fmus = read_trace(out / row["trace"]).metadata["seaair.fmus"]
        assert json.loads(fmus["usv_0"])["sha256"] == file_sha256(partner_copy)
    ids = [r["id"] for r in read_summary(out)["runs"]]
    assert len(ids) == 4  # the old results stay in the folder, under their own ids


def test_a_retrained_policy_gets_new_run_ids(tmp_path):
    policy = tmp_path / "policy"
    shutil.copytree(ROOT / "agents" / "pretrained" / "isotherm-paper-ddpg", policy)
    before = [r.id for r in expand("isotherm-paper", seeds=range(2), policy=str(policy))]
    assert before == [r.id for r in expand("isotherm-paper", seeds=range(2), policy=str(policy))]
    with open(policy / "policy.pt", "ab") as f:  # retrained: other weights
        f.write(b"\0")
    weights = [r.id for r in expand("isotherm-paper", seeds=range(2), policy=str(policy))]
    config = json.loads((policy / "config.json").read_text())
    (policy / "config.json").write_text(json.dumps({**config, "episodes_trained": 1}))
    configured = [r.id for r in expand("isotherm-paper", seeds=range(2), policy=str(policy))]
    assert len({*before, *weights, *configured}) == 6
    # a built-in controller is its code: its name and the seaair version
    assert policy_hash("contour") == f"contour@seaair-{version('seaair')}"


# ---- a summary row is trusted only with a complete trace of that run inside the folder ----------------------


def _tamper(kind: str, out: Path, rows: list[dict[str, Any]]) -> None:
    victim, other = rows[0], rows[1]
    if kind == "absolute":
        victim["trace"] = "/etc/hostname"
    elif kind == "dotdot":
        shutil.copy(out / victim["trace"], out.parent / "x.mcap")  # a real trace, but outside the folder
        victim["trace"] = "../x.mcap"
    elif kind == "symlink":
        outside = out.parent / "elsewhere.mcap"
        shutil.move(out / victim["trace"], outside)
        (out / victim["trace"]).symlink_to(outside)
    elif kind == "truncated":
        path = out / victim["trace"]
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif kind == "another-run":
        shutil.copy(out / other["trace"], out / victim["trace"])
    elif kind == "not-a-trace":
        (out / victim["trace"]).write_bytes(b"not an mcap file")


@pytest.mark.parametrize("kind", ["absolute", "dotdot", "symlink", "truncated", "another-run", "not-a-trace"])
def test_a_summary_row_without_a_good_trace_of_its_run_is_redone(tmp_path, partner_usv_fmu, capsys, kind):
    scenario, out = partner_scenario(tmp_path, partner_usv_fmu, name="partner-stale"), tmp_path / "out"
    first = batch(scenario, out, seeds=range(2))
    doc = json.loads((out / "summary.json").read_text())
    _tamper(kind, out, doc["runs"])
    (out / "summary.json").write_text(json.dumps(doc))
    capsys.readouterr()
    result = batch(scenario, out, seeds=range(2))
    said = capsys.readouterr().out
    lines = [ln for ln in said.splitlines() if "cannot be trusted" in ln]
    assert len(lines) == 1, said
    assert "batch: 1 runs marked ok in summary.json are run again" in lines[0]
    assert first.rows[0]["id"] in lines[0]
    assert result.skipped == 1 and [r["status"] for r in result.rows] == ["ok", "ok"]
    redone = result.rows[0]
    assert redone["trace"] == f"runs/{redone['id']}.mcap"
    path = out / redone["trace"]
    assert not path.is_symlink() and read_trace(path).complete
    assert read_trace(path).metadata["seaair.batch"] == {"run_id": redone["id"]}  # what the next check reads
    assert result.rows[1] == first.rows[1]  # the good row stays as it was
    if kind == "symlink":
        assert read_trace(tmp_path / "elsewhere.mcap").complete  # what the link pointed at is left alone
    # the next invocation trusts the redone row
    assert batch(scenario, out, seeds=range(2)).skipped == 2


# ---- a failed command keeps the previous file ----------------------------------------------------------------


def test_a_failing_simulation_keeps_the_previous_csv(tmp_path, partner_usv_fmu, capsys):
    out = tmp_path / "keep.csv"
    assert cli.main(["simulate", str(partner_usv_fmu), "--stop-time", "5", "--step-size", "0.5", "-o", str(out)]) == 0
    good = out.read_bytes()
    code = cli.main(["simulate", str(partner_usv_fmu), "--stop-time", "5", "--step-size", "0.5", "-o", str(out),
                     "--set", "fail_at_time=2.0"])
    assert code != 0
    assert "injected failure: fail_at_time = 2 s" in capsys.readouterr().err
    assert out.read_bytes() == good and partials(tmp_path) == []


def test_a_trace_that_cannot_be_finished_leaves_the_previous_one(tmp_path, monkeypatch):
    path = tmp_path / "keep.mcap"
    with TraceWriter(path) as trace:
        trace.event(0.0, "start", "the good run")
    good = path.read_bytes()

    def no_space(fd: int) -> None:
        raise OSError(28, "No space left on device")

    with TraceWriter(path) as trace:
        assert trace.path == path and path.read_bytes() == good  # the old trace, until this one is finished
        trace.event(1.0, "start", "the run the disk cannot hold")
        monkeypatch.setattr(os, "fsync", no_space)
        with pytest.raises(OSError, match=r"No space left on device: '.*keep\.mcap'"):
            trace.close()
    monkeypatch.undo()
    assert path.read_bytes() == good and partials(tmp_path) == []
    # finished with an error status is a finished trace: it replaces the old one
    with TraceWriter(path) as trace:
        trace.close("fmi2DoStep failed")
    back = read_trace(path)
    assert back.complete and back.metadata["seaair.run"]["status"] == "error"


def test_a_full_disk_keeps_the_previous_csv_of_simulate(tmp_path, partner_usv_fmu):
    out = tmp_path / "out.csv"
    args = ["-m", "seaair.cli", "simulate", str(partner_usv_fmu), "--step-size", "0.5", "-o", str(out)]
    subprocess.run([sys.executable, *args, "--stop-time", "10"], cwd=tmp_path, check=True, capture_output=True)
    good = out.read_bytes()
    assert len(good) < FSIZE_LIMIT
    proc = run_limited([*args, "--stop-time", "2000"], tmp_path)  # ~210 kB of CSV
    assert proc.returncode != 0
    assert "File too large" in proc.stderr and str(out) in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert out.read_bytes() == good and partials(tmp_path) == []


def test_a_full_disk_keeps_the_previous_trace_of_run(tmp_path, partner_usv_fmu):
    scenario, out = partner_scenario(tmp_path, partner_usv_fmu, name="partner-stale"), tmp_path / "keep.mcap"
    args = ["-m", "seaair.cli", "run", str(scenario), "-q", "--trace", str(out)]
    subprocess.run([sys.executable, *args], cwd=tmp_path, check=True, capture_output=True)
    good = out.read_bytes()
    proc = run_limited([*args, "--set", "duration=400"], tmp_path)
    assert proc.returncode != 0
    assert "File too large" in proc.stderr and str(out) in proc.stderr, proc.stderr
    assert out.read_bytes() == good and partials(tmp_path) == []


# ---- a full disk stops a batch with one line and keeps what is finished ------------------------------------


def _batch_args(scenario: Path, out: Path, durations: str, seeds: str) -> list[str]:
    return ["-m", "seaair", "batch", str(scenario), "--grid", f"duration={durations}", "--seeds", seeds,
            "--workers", "1", "--no-report", "-q", "--out", str(out)]


def test_a_full_disk_stops_the_batch_and_keeps_the_finished_rows(tmp_path, partner_usv_fmu):
    scenario, out = partner_scenario(tmp_path, partner_usv_fmu, name="partner-stale"), tmp_path / "out"
    subprocess.run([sys.executable, *_batch_args(scenario, out, "10", "0:1")], cwd=tmp_path, check=True,
                   capture_output=True)
    # 10 s runs fit under the limit, 400 s ones do not: the first of those stops the batch
    proc = run_limited(_batch_args(scenario, out, "10,400", "0:2"), tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    line = lines[0]
    assert line.startswith("seaair: error: cannot write ") and "/runs/" in line and ".mcap" in line
    assert "File too large" in line and "the 2 finished runs are in" in line
    assert "run the same command again to resume" in line
    rows = read_summary(out)["runs"]
    by_duration = {(r["params"]["duration"], r["seed"]): r["status"] for r in rows}
    assert by_duration == {(10, 0): "ok", (10, 1): "ok", (400, 0): "pending", (400, 1): "pending"}
    for row in rows:
        if row["status"] == "ok":
            assert read_trace(out / row["trace"]).complete
    assert partials(out) == []
    # with space again, the same command resumes
    again = subprocess.run([sys.executable, *_batch_args(scenario, out, "10,400", "0:2")], cwd=tmp_path,
                           capture_output=True, text=True, timeout=180)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "(2 already done before)" in again.stdout
    assert [r["status"] for r in read_summary(out)["runs"]] == ["ok"] * 4


def test_a_summary_that_cannot_be_written_stops_the_batch_and_stays_as_it_was(tmp_path, partner_usv_fmu):
    scenario, out = partner_scenario(tmp_path, partner_usv_fmu, name="partner-stale"), tmp_path / "out"
    subprocess.run([sys.executable, *_batch_args(scenario, out, "10", "0:1")], cwd=tmp_path, check=True,
                   capture_output=True)
    doc = read_summary(out)
    # a row of an earlier batch with a long error: the summary no longer fits under the limit
    doc["runs"].append({**doc["runs"][0], "id": "0123456789ab", "status": "failed", "error": "x" * FSIZE_LIMIT})
    (out / "summary.json").write_text(json.dumps(doc))
    before = (out / "summary.json").read_bytes()
    proc = run_limited(_batch_args(scenario, out, "10", "0:2"), tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"seaair: error: cannot write {out / 'summary.json'} (File too large)")
    assert "the 1 finished runs are in" in lines[0] and "run the same command again to resume" in lines[0]
    assert (out / "summary.json").read_bytes() == before and partials(out) == []
