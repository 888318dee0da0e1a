"""The `seaair` command line: `simulate` gives what fmpy.simulate_fmu gives, `run` writes a trace, `check`
judges an FMU against a role, and every subcommand explains itself with --help."""
from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from conftest import ROOT, built_fmu

from seaair import cli
from seaair.orchestrator.trace import read_trace


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(x) for x in row] for row in rows[1:]])


def reference(fmu: Path, step: float, stop: float, start_values: dict) -> np.ndarray:
    return fmpy.simulate_fmu(str(fmu), step_size=step, output_interval=step, stop_time=stop,
                             start_values=start_values)


def assert_same_as_fmpy(path: Path, ref: np.ndarray, fmu: Path, *, exact: bool) -> None:
    header, data = read_csv(path)
    outputs = [v.name for v in fmpy.read_model_description(str(fmu)).modelVariables if v.causality == "output"]
    assert header == ["time", *outputs]
    assert list(ref.dtype.names) == header
    assert data.shape == (len(ref), len(header))
    np.testing.assert_array_equal(data[:, 0], ref["time"])  # the same communication points
    for i, name in enumerate(header[1:], start=1):
        if exact:
            np.testing.assert_array_equal(data[:, i], ref[name].astype(float), err_msg=name)
        else:
            np.testing.assert_allclose(data[:, i], ref[name].astype(float), rtol=1e-12, atol=1e-12, err_msg=name)


def test_seaair_simulate_usv_equals_fmpy(tmp_path):
    """The installed command, defaults only: the FMU's default experiment (0 to 600 s, step 0.1 s), start
    values - what fmpy.simulate_fmu does with no times given.

    fmpy steps by the difference of two rounded communication points, (n+1)h - nh, which for h = 0.1 is
    off h by an ulp now and then; the master steps by exactly h. So the values agree to rounding here,
    and bit for bit where h is a binary fraction (the next tests)."""
    seaair = Path(sys.executable).with_name("seaair")
    cmd = [str(seaair)] if seaair.exists() else [sys.executable, "-m", "seaair"]
    fmu = built_fmu("USV")
    done = subprocess.run([*cmd, "simulate", str(fmu)], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "wrote USV.csv (9 outputs, step 0.1 s, to t = 600 s)" in done.stdout
    ref = fmpy.simulate_fmu(str(fmu), output_interval=0.1)  # fmpy's defaults: the same default experiment
    assert ref["time"][-1] == pytest.approx(600.0)
    assert_same_as_fmpy(tmp_path / "USV.csv", ref, fmu, exact=False)


def test_simulate_usv_with_set_inputs_equals_fmpy_bit_for_bit(tmp_path):
    fmu, out = built_fmu("USV"), tmp_path / "usv.csv"
    sets = {"psi_cmd": 1.0, "U_cmd": 2.25, "u_c": 0.1, "T_yaw": 2.0}
    argv = ["simulate", str(fmu), "--step-size", "0.125", "--stop-time", "30", "-o", str(out)]
    assert cli.main(argv + [a for k, v in sets.items() for a in ("--set", f"{k}={v}")]) == 0
    assert_same_as_fmpy(out, reference(fmu, 0.125, 30.0, sets), fmu, exact=True)
    _, data = read_csv(out)
    assert data[-1, 1] != data[0, 1]  # it moved


def test_simulate_eddy_with_a_probe_set_equals_fmpy_bit_for_bit(tmp_path):
    fmu, out = built_fmu("Eddy"), tmp_path / "eddy.csv"
    sets = {"probe[1].x": 120.0, "probe[1].y": -40.0, "profile": 2, "v_max": 0.3, "noise_std": 0.5, "seed": 4,
            "drift_u": -0.5, "wiggle_amp": 0.1, "wiggle_omega": 0.05}
    argv = ["simulate", str(fmu), "--step-size", "0.25", "--stop-time", "20", "-o", str(out)]
    assert cli.main(argv + [a for k, v in sets.items() for a in ("--set", f"{k}={v}")]) == 0
    assert_same_as_fmpy(out, reference(fmu, 0.25, 20.0, sets), fmu, exact=True)
    header, data = read_csv(out)
    measured, truth = data[:, header.index("probe[1].T")], data[:, header.index("probe[1].T_true")]
    assert np.std(measured - truth) == pytest.approx(0.5, rel=0.3)  # the noise is there, and it is fmpy's too


def test_simulate_writes_an_mcap_trace(tmp_path):
    out = tmp_path / "usv.mcap"
    assert cli.main(["simulate", str(built_fmu("USV")), "--stop-time", "1", "-o", str(out)]) == 0
    trace = read_trace(out)
    assert trace.message_count("/fmu/USV") == 11
    assert trace.table("/fmu/USV")["time"][-1] == pytest.approx(1.0)


def test_simulate_refuses_an_unknown_variable(tmp_path, capsys):
    assert cli.main(["simulate", str(built_fmu("USV")), "--set", "speed=3", "-o", str(tmp_path / "x.csv")]) == 2
    assert "seaair: error: --set speed: USV.fmu has no variable 'speed'" in capsys.readouterr().err


def test_run_writes_a_trace_and_returns_0(tmp_path, capsys):
    trace_path = tmp_path / "run.mcap"
    argv = ["run", "isotherm-paper", "--seed", "3", "--set", "duration=5", "--set", "eddy.noise_std=0.5",
            "--trace", str(trace_path), "-q"]
    assert cli.main(argv) == 0
    assert "ok: isotherm-paper, seed 3, 50 steps to t = 5 s" in capsys.readouterr().out
    trace = read_trace(trace_path)
    assert trace.complete
    assert trace.metadata["seaair.seeds"] == {"scenario": "3"}
    assert trace.message_count("/fmu/eddy") == 51


def test_simulate_a_system_qualifies_the_columns(tmp_path):
    out = tmp_path / "system.csv"
    ssd = ROOT / "scenarios" / "systems" / "isotherm.ssd"
    argv = ["simulate", str(ssd), "--step-size", "1", "--stop-time", "5", "--set", "usv_0.x0=250", "-o", str(out)]
    assert cli.main(argv) == 0
    header, data = read_csv(out)
    assert header[0] == "time" and "usv_0.x" in header and "eddy.probe[1].T" in header and "usv_2.soc" in header
    assert data.shape == (6, len(header))
    assert data[0, header.index("usv_0.x")] == 250.0
    # the system's connections are live: probe 1 moves with usv_0, the unconnected probe 5 stays put
    assert len(set(data[:, header.index("eddy.probe[1].T_true")])) == 6
    assert len(set(data[:, header.index("eddy.probe[5].T_true")])) == 1


def test_simulate_a_system_needs_a_step_size(tmp_path, capsys):
    ssd = ROOT / "scenarios" / "systems" / "isotherm.ssd"
    assert cli.main(["simulate", str(ssd), "-o", str(tmp_path / "x.csv")]) == 2
    assert "give --step-size, since the system's ssd:DefaultExperiment gives none" in capsys.readouterr().err
    argv = ["simulate", str(ssd), "--step-size", "1", "--set", "boat.x0=1", "-o", str(tmp_path / "x.csv")]
    assert cli.main(argv) == 2
    assert "the system has no component 'boat'" in capsys.readouterr().err


def test_run_that_fails_returns_1(tmp_path, capsys):
    argv = ["run", "isotherm-paper", "--set", "duration=1", "--set", "usv_0.T_yaw=0.0", "--trace",
            str(tmp_path / "f.mcap"), "-q"]
    assert cli.main(argv) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    (line,) = captured.err.splitlines()  # one line: what failed, and that the trace is finished
    assert line.startswith("seaair: error: usv_0: fmi2ExitInitializationMode returned Error")
    assert line.endswith(f"the trace {tmp_path / 'f.mcap'} is finished and holds the run up to t = 0 s")


def test_run_writes_to_out_by_default(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "isotherm-paper", "--set", "duration=1", "-q"]) == 0
    assert (tmp_path / "out" / "isotherm-paper-seed1.mcap").exists()


@pytest.mark.parametrize("argv, message", [
    (["run", "nowhere"], "seaair: error: no scenario 'nowhere'"),
    (["run", "isotherm-paper", "--set", "sead=3"], "did you mean 'seed'?"),
    (["run", "isotherm-paper", "--set", "noise"], "expected NAME=VALUE"),
])
def test_run_errors_are_one_line_and_exit_2(argv, message, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_check_accepts_a_fitting_fmu_and_refuses_another(capsys):
    assert cli.main(["check", str(built_fmu("USV")), "--role", "usv"]) == 0
    assert "OK: USV.fmu can play 'usv'" in capsys.readouterr().out
    assert cli.main(["check", str(built_fmu("Eddy")), "--role", "usv"]) == 1
    assert "Not usable as 'usv'" in capsys.readouterr().err


def test_demo_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["demo", "--duration", "600"]) == 0
    demo = tmp_path / "out" / "demo"
    assert (demo / "rendezvous-eddy.mcap").exists()
    assert (demo / "rendezvous-eddy.pdf").read_bytes().startswith(b"%PDF")
    out = capsys.readouterr().out
    assert "demo: USVs read" in out and "UAV energy used" in out and "m from their isotherms on average" in out
    assert f"demo: report {Path('out') / 'demo' / 'rendezvous-eddy.pdf'}" in out


def subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = cli.build_parser()
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices


def subcommands() -> list[str]:
    return list(subparsers())


def test_every_subcommand_is_listed():
    assert {"simulate", "run", "check", "demo"} <= set(subcommands())


@pytest.mark.parametrize("argv", [["--help"]] + [[c, "--help"] for c in subcommands()])
def test_help_exits_0_with_text(argv, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: seaair")
    assert len(out.splitlines()) > 3


def test_no_command_prints_help(capsys):
    assert cli.main([]) == 0
    assert "COMMAND" in capsys.readouterr().out


def test_train_offers_exactly_the_learners_presets():
    # The choices are written out so that `seaair --help` loads no torch; this keeps them the learners' own.
    from seaair.agents import ddpg, maddpg, shared

    (preset,) = [a for a in subparsers()["train"]._actions if a.dest == "preset"]
    assert set(preset.choices) == set(ddpg.PRESETS) | set(maddpg.PRESETS) | set(shared.PRESETS)
