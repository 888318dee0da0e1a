"""Hostile inputs to a single run: an FMU that crashes its process, SIGTERM, names that are paths, runaway
settings, and mistakes on the command line. Each case asserts the one-line message and that nothing good was
lost (the trace is finished and holds every step before the failure)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import SCENARIOS, built_fmu, partner_scenario

from seaair import cli
from seaair.orchestrator.scenario import load_scenario
from seaair.orchestrator.trace import read_trace
from seaair.runs import run


def seaair_cmd() -> list[str]:
    exe = Path(sys.executable).with_name("seaair")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "seaair"]


def wait_for_trace(folder: Path, trace: Path, size: int, timeout_s: float = 60.0) -> None:
    """Until the run's trace, still being written beside its final name, has `size` bytes (a fixed sleep is too
    short on a loaded machine: start-up alone can take seconds)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if any(p.stat().st_size >= size for p in folder.glob(f".{trace.name}.partial-*")):
            return
        time.sleep(0.1)
    raise AssertionError(f"{trace.name} had not reached {size} bytes after {timeout_s} s")


def crashing_scenario(tmp: Path, crash_at: float = 3.0, fault: str = "crash_at_time") -> Path:
    """The PartnerUSV scenario whose `fault` (segfault, or hang for good) strikes at crash_at."""
    duration = 1000.0 if fault == "hang_at_time" else 10.0  # a hung run must not end by itself
    return partner_scenario(tmp, built_fmu("testing/PartnerUSV"), name="crash", duration=duration,
                            parameters={f"usv_0.{fault}": crash_at})


def test_a_segfault_in_a_single_run_keeps_every_step_before_it(tmp_path):
    trace = tmp_path / "c.mcap"
    proc = subprocess.run([*seaair_cmd(), "run", str(crashing_scenario(tmp_path)), "--trace", str(trace), "-q"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert proc.stdout == ""
    (line,) = proc.stderr.splitlines()
    assert line == (f"seaair: error: usv_0: the run's process died of SIGSEGV at t = 3 s (in an FMI call of "
                    f"usv_0); the trace {trace} is finished and holds the run up to t = 3 s")
    t = read_trace(trace)
    assert t.complete, t.problem
    times = [round(s, 6) for s, _ in t.messages("/fmu/usv_0")]
    assert times == [0.5 * k for k in range(7)]  # t = 0 .. 3 s: every recorded step before the crash
    last = t.events()[-1]
    assert last["name"] == "fmu_crash" and last["level"] == "error"
    assert last["fields"]["component"] == "usv_0" and last["fields"]["signal"] == "SIGSEGV"
    assert last["fields"]["time_s"] == 3.0
    assert "do_step" in last["fields"]["output_tail"]  # the child's Python stack at the crash
    assert t.metadata["seaair.run"]["status"] == "error"


def test_ctrl_c_ends_a_run_whose_fmu_hangs_in_native_code(tmp_path):
    # The FMU never returns from fmi2DoStep at t = 3 s, so the child cannot even run its SIGINT handler: after
    # the grace period the parent kills it and still finishes the trace with every step before the hang.
    trace = tmp_path / "h.mcap"
    env = {**os.environ, "SEAAIR_INTERRUPT_GRACE_S": "1"}
    scenario = crashing_scenario(tmp_path, 3.0, "hang_at_time")
    proc = subprocess.Popen([*seaair_cmd(), "run", str(scenario), "--trace", str(trace), "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    wait_for_trace(tmp_path, trace, 1)  # the run has started
    time.sleep(2.0)  # well past t = 3 s of a run that steps in milliseconds
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "seaair: interrupted (run)"
    t = read_trace(trace)
    assert t.complete, t.problem
    assert [round(s, 6) for s, _ in t.messages("/fmu/usv_0")] == [0.5 * k for k in range(7)]
    last = t.events()[-1]
    assert last["name"] == "fmu_crash" and last["fields"]["component"] == "usv_0"
    assert last["fields"]["signal"] == "SIGKILL" and last["fields"]["time_s"] == 3.0


def test_a_crashed_run_in_process_is_what_isolation_prevents(tmp_path):
    # The same crash without isolation takes the process down with it: what `--in-process` trades away.
    code = (f"import sys; sys.argv = ['seaair', 'run', {str(crashing_scenario(tmp_path))!r}, '--in-process', "
            f"'-q', '--trace', {str(tmp_path / 'x.mcap')!r}]; from seaair.cli import main; sys.exit(main())")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGSEGV


def test_an_isolated_run_writes_the_same_trace_messages_as_an_in_process_one(tmp_path):
    scenario = load_scenario("isotherm-paper", {"duration": 200.0, "seed": 4})
    a = run(scenario, "isotherm-paper-ddpg", tmp_path / "a.mcap", isolate=True)
    b = run(scenario, "isotherm-paper-ddpg", tmp_path / "b.mcap")
    assert a.status == b.status == "ok" and a.metrics == b.metrics
    ta, tb = read_trace(a.trace), read_trace(b.trace)
    assert sorted(ta.topics) == sorted(tb.topics)
    for topic in tb.topics:
        assert ta.raw_messages(topic) == tb.raw_messages(topic), topic


def test_an_isolated_run_refuses_a_policy_that_does_not_fit_like_an_in_process_one(tmp_path, capsys):
    assert cli.main(["run", "rendezvous-paper", "--policy", "isotherm-paper-ddpg", "-q", "--trace",
                     str(tmp_path / "t.mcap")]) == 2
    assert "acts in mission 1" in capsys.readouterr().err
    assert not (tmp_path / "t.mcap").exists()


def test_sigterm_ends_a_run_like_ctrl_c_with_the_trace_finished(tmp_path):
    trace = tmp_path / "long.mcap"
    proc = subprocess.Popen([*seaair_cmd(), "run", "isotherm-paper", "--policy", "contour", "--set",
                             "duration=100000", "--trace", str(trace), "-q"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    wait_for_trace(tmp_path, trace, 100_000)  # a chunk of steps flushed: the child is stepping
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "seaair: interrupted (run)"
    t = read_trace(trace)
    assert t.complete, t.problem
    assert t.events()[-1]["name"] == "run.interrupted"
    assert t.metadata["seaair.run"]["status"] == "interrupted"
    assert t.message_count("/fmu/usv_0") > 10


@pytest.mark.parametrize("name", ["../../../tmp/x", "/etc/cron.d/x", "a/b", ".hidden", "x y"])
def test_a_scenario_name_is_not_a_path(name, tmp_path, capsys, monkeypatch):
    src = (SCENARIOS / "isotherm-paper.toml").read_text()
    path = tmp_path / "s.toml"
    system = json.dumps(str(SCENARIOS / "systems" / "isotherm.ssd"))
    path.write_text(src.replace('name = "isotherm-paper"', f"name = {json.dumps(name)}")
                    .replace('system = "systems/isotherm.ssd"', f"system = {system}"))
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", str(path), "--set", "duration=1", "-q"]) == 2
    err = capsys.readouterr().err
    assert "key 'name': expected a name of letters, digits, '.', '_' and '-'" in err
    assert list(tmp_path.rglob("*.mcap")) == []


def test_an_unsafe_file_name_cannot_name_the_outputs(tmp_path, capsys):
    path = tmp_path / "my scenario.toml"
    text = (SCENARIOS / "isotherm-paper.toml").read_text().replace('name = "isotherm-paper"\n', "")
    path.write_text(text.replace('system = "systems/isotherm.ssd"',
                                 f"system = {json.dumps(str(SCENARIOS / 'systems/isotherm.ssd'))}"))
    assert cli.main(["run", str(path), "--set", "duration=1", "-q", "--trace", str(tmp_path / "t.mcap")]) == 2
    assert "missing key 'name': the file name 'my scenario' cannot name output files" in capsys.readouterr().err


@pytest.mark.parametrize(("sets", "fragment"), [
    (["step_size=1e-300"], "t + h == t"),
    (["duration=1e300"], "at most 31622400 (366 days)"),
    (["step_size=1e-6", "duration=3e6"], "at most 1e+09 steps"),
])
def test_runaway_settings_are_refused_with_the_reason(sets, fragment, capsys):
    argv = ["run", "isotherm-paper", "-q", *[x for s in sets for x in ("--set", s)]]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("seaair: error: ") and fragment in err and len(err.splitlines()) == 1


@pytest.mark.parametrize(("argv", "fragment"), [
    (["eval", "isotherm-paper", "--policy", "contour", "--episodes", "-3"], "argument --episodes: expected at least 1"),
    (["train", "isotherm-paper", "--algo", "ddpg", "--episodes", "-1", "--out", "x"],
     "argument --episodes: expected at least 1, got -1"),
    (["run", "isotherm-paper", "--seed", str(2**31)], "argument --seed: expected at least 0 and at most 2147483647"),
    (["simulate", "x.fmu", "--step-size", "inf"], "argument --step-size: expected a positive, finite number"),
    (["simulate", "x.fmu", "--step-size", "0"], "argument --step-size: expected a positive, finite number"),
    (["demo", "--duration", "-5"], "argument --duration: expected a positive, finite number"),
])
def test_command_line_mistakes_are_one_line_and_exit_2(argv, fragment, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stop:
        cli.main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("seaair: error: ") and fragment in err, err
    assert list(tmp_path.iterdir()) == []


def test_an_mcap_from_another_tool_is_not_a_seaair_trace(tmp_path, capsys):
    from mcap.writer import Writer

    foreign = tmp_path / "ros.mcap"
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="another-tool")
        schema = w.register_schema(name="x", encoding="jsonschema", data=b"{}")
        channel = w.register_channel(topic="/x", message_encoding="json", schema_id=schema)
        w.add_message(channel_id=channel, log_time=1, publish_time=1, data=b"{}")
        w.finish()
    assert cli.main(["report", str(foreign), "-o", str(tmp_path / "r.pdf")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("seaair: error: ") and "is not a seaair trace" in err
    assert not (tmp_path / "r.pdf").exists()


def test_an_unexpected_error_is_one_line_and_debug_shows_the_traceback(monkeypatch, capsys):
    import seaair.runs

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(seaair.runs, "run", broken)
    assert cli.main(["run", "isotherm-paper", "-q"]) == 1
    err = capsys.readouterr().err
    assert err == "seaair: error: RuntimeError: boom (a bug in seaair? run with --debug for the traceback)\n"
    assert cli.main(["--debug", "run", "isotherm-paper", "-q"]) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and err.endswith("--debug for the traceback)\n")


def test_the_lifeline_ends_an_orphaned_run(tmp_path):
    # The supervising process killed hard: its child sees EOF on its lifeline and exits, no orphan keeps running.
    code = ("import sys; from seaair.cli import main; sys.exit(main(['run', 'isotherm-paper', '--policy', 'contour', "
            f"'--set', 'duration=100000', '-q', '--trace', {str(tmp_path / 'o.mcap')!r}]))")
    parent = subprocess.Popen([sys.executable, "-c", code])
    wait_for_trace(tmp_path, tmp_path / "o.mcap", 1)  # the run has started, in its child
    children = subprocess.run(["pgrep", "-P", str(parent.pid)], capture_output=True, text=True).stdout.split()
    assert children, "the run has a child process"
    parent.kill()
    parent.wait()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(Path(f"/proc/{c}").exists() and
                                              "Z" not in Path(f"/proc/{c}/stat").read_text().split()[2]
                                              for c in children):
        time.sleep(0.2)
    alive = [c for c in children if Path(f"/proc/{c}").exists()
             and "Z" not in Path(f"/proc/{c}/stat").read_text().split()[2]]
    for c in alive:
        os.kill(int(c), signal.SIGKILL)
    assert not alive, "the child outlived its supervisor"



@pytest.mark.parametrize(("argv", "fragment"), [
    (["--seeds", "0:2147483648"], "2147483648 runs (seeds x grid): more than 100000 in one batch"),
    (["--seeds", "0:400", "--grid", "usv_0.U0=1,1.5,2", "--grid", "eddy.noise_std=0,0.5,1,2"],
     "4800 runs (seeds x grid): more than"),
    (["--workers", "0"], "argument --workers: expected at least 1, got 0"),
    (["--retries", "-1"], "argument --retries: expected at least 0"),
    (["--timeout", "-4"], "argument --timeout: expected a positive, finite number of seconds"),
])
def test_absurd_batches_are_refused_before_planning(argv, fragment, tmp_path, capsys, monkeypatch):
    import seaair.batch

    monkeypatch.setattr(seaair.batch, "MAX_RUNS", 4000 if "4800" in fragment else seaair.batch.MAX_RUNS)
    started = time.monotonic()
    try:
        code = cli.main(["batch", "isotherm-paper", *argv, "--out", str(tmp_path / "b"), "-q"])
    except SystemExit as stop:
        code = stop.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("seaair: error: ") and fragment in err and len(err.splitlines()) == 1, err
    assert time.monotonic() - started < 5  # refused up front, not after loading thousands of scenarios
    assert not (tmp_path / "b").exists()


def test_a_large_batch_shows_its_planning_progress(tmp_path, capsys):
    import seaair.batch

    plan = seaair.batch.expand("isotherm-paper", seeds=range(seaair.batch.PLAN_PROGRESS_AT), policy="contour",
                               progress=True)
    assert len(plan) == seaair.batch.PLAN_PROGRESS_AT
    assert "planning" in capsys.readouterr().err


class _Payload:
    def __reduce__(self):
        return (print, ("this must never run",))


def test_a_refused_training_state_names_the_file_and_never_advises_unsafe_loading(tmp_path, capsys):
    import torch

    out = tmp_path / "t"
    out.mkdir()
    torch.save({"learner": _Payload(), "episode": 1, "history": "[]"}, out / "training_state.pt")
    code = cli.main(["train", "isotherm-paper", "--algo", "ddpg", "--episodes", "2", "--resume", "--out", str(out),
                     "-q", "--set", "duration=10"])
    captured = capsys.readouterr()
    assert code == 2 and "this must never run" not in captured.out
    (line,) = captured.err.splitlines()
    assert line.startswith(f"seaair: error: {out / 'training_state.pt'} is not a training state that loads safely")
    assert "weights_only=False" not in line and "Traceback" not in line
