"""Scenario batches (seaair.batch): seeds x grid expansion, run ids, crash isolation, timeouts,
retries, resume after an interruption, a Dask cluster giving the local pool's summary, and summary rows
that agree with the runs' traces."""
from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, partner_scenario

from seaair import cli
from seaair.batch import (
    BatchError,
    BatchResult,
    expand,
    flatten,
    parse_grid,
    parse_seeds,
    read_summary,
    run_batch,
)
from seaair.orchestrator.trace import read_trace

# A fault-injection grid on the partner USV: fine, fmi2Error at t = 2 s, SIGSEGV at t = 3 s, and both
# (the error comes first).
FAULT_GRID = {"usv_0.crash_at_time": [-1.0, 3.0], "usv_0.fail_at_time": [-1.0, 2.0]}
MISSION = dict(seeds=range(0, 3), sets={"duration": 60.0}, policy="contour")  # a run ~0.5 s


def quiet_batch(scenario: str | Path, **kwargs: Any) -> BatchResult:
    """A batch without progress bar or PDF report (the report is the reports package's to test)."""
    return run_batch(scenario, progress=False, report=False, **kwargs)


def by_params(rows: list[dict[str, Any]]) -> dict[tuple, dict[str, Any]]:
    return {tuple(sorted(r["params"].items())) + (("seed", r["seed"]),): r for r in rows}


def assert_rows_match_traces(out: Path, rows: list[dict[str, Any]]) -> None:
    """status ok <=> the trace is complete with no fmu_error event; metrics = the trace's final metrics."""
    for row in rows:
        assert row["trace"] == f"runs/{row['id']}.mcap"
        trace = read_trace(out / row["trace"])
        clean = trace.complete and not any(e["name"] in ("fmu_error", "fmu_crash") for e in trace.events())
        assert (row["status"] == "ok") == clean, (row, trace.problem)
        if "/mission/metrics" in trace.topics:
            final = [p for _, p in trace.messages("/mission/metrics") if p.get("agent") == "all"]
            expected = flatten({k: v for k, v in final[-1].items() if k != "agent"}) if final else {}
            assert row["metrics"] == expected
        elif row["status"] == "ok":
            assert row["metrics"] == {}  # a plain run has no mission metrics


# ---- planning: seeds x grid -------------------------------------------------------------------------------


def test_seeds_are_half_open_ranges():
    assert parse_seeds("0:4") == range(0, 4)
    assert parse_seeds("7") == range(7, 8)
    assert parse_seeds(None) is None
    for bad in ("4:2", "3:3", "a:b", "-1:3", "1:2:3", ""):
        with pytest.raises(BatchError, match="--seeds"):
            parse_seeds(bad)


def test_grid_values_are_read_like_set_values():
    grid = parse_grid(["eddy.noise_std=0,0.5, 1", 'mission.direction="ccw",cw', "x.y=[1,2],[3, 4]", "a.b=true"])
    assert grid == {"eddy.noise_std": [0, 0.5, 1], "mission.direction": ["ccw", "cw"], "x.y": [[1, 2], [3, 4]],
                    "a.b": [True]}
    for bad, why in (("eddy.noise_std", "NAME=V1,V2"), ("=1,2", "NAME=V1,V2"), ("eddy.noise_std=1,,2", "empty"),
                     ("eddy.noise_std=0.5,1,0.5", "twice")):
        with pytest.raises(BatchError, match=why):
            parse_grid([bad])
    with pytest.raises(BatchError, match="already a grid axis"):
        parse_grid(["eddy.noise_std=0", "eddy.noise_std=1"])


def test_expand_is_the_cartesian_product_with_stable_distinct_ids():
    grid = {"eddy.noise_std": [0.0, 0.5], "usv_0.U0": [1.0, 1.5]}
    runs = expand("isotherm-paper", seeds=range(0, 3), grid=grid, policy="contour")
    assert len(runs) == 2 * 2 * 3
    combos = [(r.params["eddy.noise_std"], r.params["usv_0.U0"], r.seed) for r in runs]
    assert combos == [(n, u, s) for n in (0.0, 0.5) for u in (1.0, 1.5) for s in range(3)]  # seeds innermost
    assert len({r.id for r in runs}) == len(runs)
    assert all(r.overrides["seed"] == r.seed for r in runs)
    again = expand("isotherm-paper", seeds=range(0, 3), grid=grid, policy="contour")
    assert [r.id for r in again] == [r.id for r in runs]  # stable: what makes resuming possible
    # the policy and the seed are part of a run's identity; a spelling of the same value is not
    plain = expand("isotherm-paper", seeds=range(0, 3), grid=grid)
    assert not {r.id for r in plain} & {r.id for r in runs}
    same = expand("isotherm-paper", grid={"usv_0.U0": [1.5, 1.50]}, policy="contour")
    assert len(same) == 1
    one = expand("isotherm-paper")
    assert len(one) == 1 and one[0].seed == 1  # no seeds: the scenario's own


def test_bad_grid_names_and_values_stop_the_batch_before_it_runs(tmp_path):
    with pytest.raises(BatchError, match="nope"):
        expand("isotherm-paper", grid={"eddy.nope": [1.0]})
    with pytest.raises(BatchError, match=r"U0"):
        expand("isotherm-paper", grid={"usv_0.U0": [1.0, "fast"]})
    with pytest.raises(BatchError, match="not both"):
        expand("isotherm-paper", seeds=range(2), grid={"seed": [1, 2]})
    with pytest.raises(BatchError, match="no scenario"):
        expand("no-such-scenario")
    code = cli.main(["batch", "isotherm-paper", "--grid", "eddy.nope=1,2", "--out", str(tmp_path / "o")])
    assert code == 2
    assert not (tmp_path / "o").exists()


def test_batch_help_explains_seeds_and_grid(capsys):
    with pytest.raises(SystemExit):
        cli.main(["batch", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "half-open" in text and "cartesian product" in text and "--scheduler" in text


# ---- crash isolation, failures, retries, timeouts --------------------------------------------------------


@pytest.fixture(scope="module")
def faults(tmp_path_factory, partner_usv_fmu):
    tmp = tmp_path_factory.mktemp("faults")
    scenario = partner_scenario(tmp, partner_usv_fmu, name="partner-batch")
    out = tmp / "local"
    result = quiet_batch(scenario, out=out, grid=FAULT_GRID, workers=2, retries=1)
    return scenario, out, result


def test_a_crashing_run_is_recorded_and_the_others_finish(faults):
    _, out, result = faults
    rows = by_params(result.rows)
    fine = rows[(("usv_0.crash_at_time", -1.0), ("usv_0.fail_at_time", -1.0), ("seed", 0))]
    error = rows[(("usv_0.crash_at_time", -1.0), ("usv_0.fail_at_time", 2.0), ("seed", 0))]
    crash = rows[(("usv_0.crash_at_time", 3.0), ("usv_0.fail_at_time", -1.0), ("seed", 0))]
    assert fine["status"] == "ok" and fine["error"] is None and fine["steps"] == 20
    assert error["status"] == "failed" and "injected failure: fail_at_time = 2 s" in error["error"]
    assert crash["status"] == "failed"
    assert crash["error"] == "usv_0: the run's process died of SIGSEGV at t = 3 s (in an FMI call of usv_0)"
    # --retries 1: every failing run was tried twice, the fine one once
    assert [r["attempts"] for r in result.rows] == [1 if r["status"] == "ok" else 2 for r in result.rows]
    # the run was supervised: its trace is finished, holds every step before the crash, and says what happened
    trace = read_trace(out / crash["trace"])
    assert trace.complete and trace.message_count("/fmu/usv_0") == 7  # t = 0 .. 3 s
    event = trace.events()[-1]
    assert event["name"] == "fmu_crash" and event["fields"]["signal"] == "SIGSEGV"
    assert "do_step" in event["fields"]["output_tail"]  # faulthandler's stack of the crashed process
    assert_rows_match_traces(out, result.rows)


def test_the_summary_files_agree(faults):
    _, out, result = faults
    doc = read_summary(out)
    assert [r["id"] for r in doc["runs"]] == [r["id"] for r in result.rows]
    with open(out / "summary.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [(r["id"], r["status"], r["params.usv_0.crash_at_time"]) for r in table] == [
        (r["id"], r["status"], repr(r["params"]["usv_0.crash_at_time"])) for r in doc["runs"]]
    assert {"id", "seed", "status", "error", "trace", "wall_s"} <= set(table[0])


def test_failed_runs_are_redone_and_ok_runs_skipped(faults, tmp_path):
    scenario, out, first = faults
    copy = tmp_path / "again"
    subprocess.run(["cp", "-a", str(out), str(copy)], check=True)
    before = {r["id"]: (copy / r["trace"]).stat().st_mtime_ns for r in first.rows}
    result = quiet_batch(scenario, out=copy, grid=FAULT_GRID, workers=2)
    assert result.skipped == 1
    for row in result.rows:
        changed = (copy / row["trace"]).stat().st_mtime_ns != before[row["id"]]
        assert changed == (row["status"] != "ok")
        assert row["attempts"] == 1  # this invocation's attempts


def test_a_run_past_its_timeout_is_killed(tmp_path, partner_usv_fmu):
    scenario = partner_scenario(tmp_path, partner_usv_fmu, name="partner-batch")
    t0 = time.monotonic()
    # (4 s: past a loaded machine's start-up of the supervised run, so that its trace is open when it is killed)
    result = quiet_batch(scenario, out=tmp_path / "out", sets={"duration": 1e6}, timeout=4.0)
    (row,) = result.rows
    assert row["status"] == "timeout" and row["error"].startswith("timeout: killed after 4 s")
    assert 4.0 <= row["wall_s"] < 12 and time.monotonic() - t0 < 24
    assert_rows_match_traces(tmp_path / "out", result.rows)


# ---- resume after an interruption ------------------------------------------------------------------------


def test_an_interrupted_batch_resumes_without_redoing_finished_runs(tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "seaair", "batch", "isotherm-paper", "--seeds", "0:5",
           "--set", "duration=300", "--policy", "contour", "--workers", "1", "--no-report", "-q", "--out", str(out)]
    # its own session, so that SIGINT to its group is a Ctrl-C in a terminal: batch and runs alike; SIGINT
    # handled as a terminal's, even when pytest itself runs as a background job (which ignores SIGINT, and a
    # child inherits that)
    proc = subprocess.Popen(cmd, cwd=ROOT, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if (out / "summary.json").exists():
                done = [r for r in read_summary(out)["runs"] if r["status"] == "ok"]
                if len(done) >= 2:
                    break
            if proc.poll() is not None:
                break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, output.decode()[-2000:]
    rows = read_summary(out)["runs"]  # valid JSON: written atomically
    finished = {r["id"]: (out / r["trace"]).stat().st_mtime_ns for r in rows if r["status"] == "ok"}
    assert 2 <= len(finished) < 5 and all(r["status"] in ("ok", "pending") for r in rows)

    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stdout + again.stderr
    assert f"({len(finished)} already done before)" in again.stdout
    rows = read_summary(out)["runs"]
    assert [r["status"] for r in rows] == ["ok"] * 5
    for r in rows:
        if r["id"] in finished:  # not run again
            assert (out / r["trace"]).stat().st_mtime_ns == finished[r["id"]]
    assert_rows_match_traces(out, rows)


# ---- Dask ------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dask_scheduler():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        yield c.scheduler_address


def comparable(rows: list[dict[str, Any]]) -> list[tuple]:
    return [(r["id"], r["seed"], r["params"], r["status"], r["metrics"], r["steps"], r["trace"]) for r in rows]


def test_a_dask_cluster_gives_the_local_pools_summary(dask_scheduler, tmp_path):
    local = quiet_batch("isotherm-paper", out=tmp_path / "local", workers=2, **MISSION)
    remote = quiet_batch("isotherm-paper", out=tmp_path / "dask", scheduler=dask_scheduler, **MISSION)
    assert [r["status"] for r in local.rows] == ["ok"] * 3
    assert comparable(remote.rows) == comparable(local.rows)
    assert local.rows[0]["metrics"]["within_tolerance_frac"] is not None
    for out, result in ((tmp_path / "local", local), (tmp_path / "dask", remote)):
        assert_rows_match_traces(out, result.rows)
    # the traces came back from the workers: same messages as the local ones
    for a, b in zip(local.rows, remote.rows):
        ta, tb = read_trace(tmp_path / "local" / a["trace"]), read_trace(tmp_path / "dask" / b["trace"])
        assert ta.raw_messages("/agents/usv_0") == tb.raw_messages("/agents/usv_0")


def test_a_crash_on_a_dask_worker_costs_only_that_run(dask_scheduler, faults, tmp_path):
    scenario, _, local = faults
    remote = quiet_batch(scenario, out=tmp_path / "dask", grid=FAULT_GRID, scheduler=dask_scheduler, retries=1)
    assert [(r["id"], r["status"], r["attempts"]) for r in remote.rows] == [
        (r["id"], r["status"], r["attempts"]) for r in local.rows]
    crash = [r for r in remote.rows if "SIGSEGV" in (r["error"] or "")]
    assert len(crash) == 1
    assert_rows_match_traces(tmp_path / "dask", remote.rows)


# ---- the PDF report --------------------------------------------------------------------------------------


def test_the_report_is_made_from_the_batch_folder_and_a_failing_report_is_only_said(tmp_path, monkeypatch, capsys):
    import seaair.reports
    from seaair.batch import make_batch_report

    def broken(src, output):
        raise RuntimeError("no fonts")

    monkeypatch.setattr(seaair.reports, "make_report", broken)
    assert make_batch_report(tmp_path) is None
    assert "the PDF report failed (RuntimeError: no fonts); the summary is in" in capsys.readouterr().err
    calls = []

    def make_report(src, output):
        calls.append((Path(src), Path(output)))
        Path(output).write_bytes(b"%PDF-1.4\n")

    monkeypatch.setattr(seaair.reports, "make_report", make_report)
    assert make_batch_report(tmp_path) == tmp_path / "report.pdf"
    assert calls == [(tmp_path, tmp_path / "report.pdf")]
