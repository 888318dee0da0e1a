"""Memory: a C master (fmus/tests/fmu_driver.c) runs each FMU binary through the whole FMI API under valgrind:
no leak, no invalid access."""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import fmpy
import pytest
from fmu_helpers import model_description, unzipped

ROOT = Path(__file__).resolve().parents[1]
DRIVER = ROOT / "fmus" / "tests" / "fmu_driver.c"
STEPS = 3000

# Values set before initialization: parameters and inputs that make every FMU do real work.
STARTS = {
    "USV": {"psi0": 0.3, "psi_cmd": 2.0, "U_cmd": 2.0, "u_c": 0.1, "v_c": -0.05, "E_bat": 50.0},
    "Eddy": {"profile": 2, "v_max": 0.3, "noise_std": 0.7, "seed": 5, "wiggle_amp": 0.2, "wiggle_omega": 0.01,
             "drift_u": -0.05, "probe[1].x": 120.0, "probe[1].y": 250.0,
             "probe[2].x": 300.0, "probe[2].y": 200.0},
    "UAV": {"launch": True, "V_cmd": 22.0, "range_out": 20e3},  # out, back and landed within 3000 s
    # 128 probes declared, 3 in use, one placed beyond them (evaluated when set)
    "Eddy128": {"profile": 2, "v_max": 0.3, "noise_std": 0.7, "seed": 5, "n_probes": 3, "probe[1].x": 120.0,
                "probe[3].y": 250.0, "probe[100].x": 300.0, "probe[128].y": 200.0},
}
STEP_SIZE = {"USV": 0.5, "Eddy": 1.0, "UAV": 1.0, "Eddy128": 1.0}


def _tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        pytest.fail(f"{name} is not on PATH: the memory check needs it (e.g. `apt-get install {name}`)")
    return path


@pytest.fixture(scope="module")
def driver(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("driver") / "fmu_driver"
    headers = os.path.join(os.path.dirname(fmpy.__file__), "c-code")
    cmd = [_tool("gcc"), "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-O1", f"-I{headers}",
           str(DRIVER), "-o", str(exe), "-ldl"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return exe


def _driver_args(fmu: Path) -> list[str]:
    md = model_description(fmu)
    variables = {v.name: v for v in md.modelVariables}
    args = []
    for name, value in STARTS[md.modelName].items():
        v = variables[name]
        args.append(f"{v.type[0].lower()}:{v.valueReference}={float(value)!r}")
    args += [f"o:{v.valueReference}" for v in md.modelVariables
             if v.causality == "output" and v.type == "Real"]
    return args


@pytest.mark.parametrize("name", ["Eddy", "Eddy128", "USV", "UAV"])
def test_thousands_of_steps_state_round_trips_and_reset_leak_nothing_under_valgrind(request, driver, name):
    valgrind = _tool("valgrind")
    fmu = request.getfixturevalue(f"{name.lower()}_fmu")
    md = model_description(fmu)
    library = Path(unzipped(fmu)) / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    cmd = [valgrind, "--error-exitcode=1", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
           "--show-leak-kinds=definite,indirect", "-q",
           str(driver), str(library), md.guid, str(STEPS), str(STEP_SIZE[name]), *_driver_args(fmu)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "steps, state round trips and reset all ok" in proc.stdout
    # the refused GUID and the garbage states were reported through the logger, not by crashing
    assert "GUID" in proc.stderr and "fmi2DeSerializeFMUstate" in proc.stderr
    assert "Invalid" not in proc.stderr and "definitely lost" not in proc.stderr
