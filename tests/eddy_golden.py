"""Reference runs of the shipped 8-probe Eddy FMU whose outputs must stay bit for bit what they were before the
probe count became a parameter (tests/data/eddy8_golden.npz, recorded from the FMU built before that change).

Three runs: fmpy's simulate_fmu of the FMU alone on two eddies (inputs set before every step: the doStep
path), and the Master on the shipped rendezvous system with rendezvous-eddy's eddy (inputs set after every step
and read back: the path of a probe that moved between steps). `python tests/eddy_golden.py` records them anew;
only do that for a change that is meant to change the outputs.
"""
from __future__ import annotations

import platform
import sys
from pathlib import Path

import fmpy
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "data" / "eddy8_golden.npz"
PROBES = 8
OUTPUTS = [f"probe[{i}].{q}" for i in range(1, PROBES + 1) for q in ("T", "T_true", "dTdx", "dTdy", "u", "v")]
OUTPUTS += ["centre_x", "centre_y"]

REALISTIC = {  # rendezvous-eddy's eddy
    "profile": 2, "x0": 0.0, "y0": 0.0, "a": 50000.0, "b": 40000.0, "theta": 0.3, "dT": 2.0, "T_bg": 18.0,
    "dTdy_bg": -1e-5, "v_max": -0.3, "drift_u": -0.05, "drift_v": -0.01, "wiggle_amp": 0.05, "wiggle_mode": 3,
    "wiggle_omega": 3.6e-5, "noise_std": 0.05, "seed": 7,
}
PAPER = {"noise_std": 0.7071067811865476}


def _probe_inputs(times: np.ndarray, scale: float, centre: tuple[float, float]) -> np.ndarray:
    """Probe k on a circle of radius (k + 1) * scale around centre, at its own angular speed."""
    dtype = [("time", np.float64)] + [(f"probe[{k}].{c}", np.float64) for k in range(1, PROBES + 1) for c in "xy"]
    rows = np.zeros(len(times), dtype=dtype)
    rows["time"] = times
    for k in range(1, PROBES + 1):
        a = 0.3 * k + times * 1e-3 * k
        rows[f"probe[{k}].x"] = centre[0] + k * scale * np.cos(a)
        rows[f"probe[{k}].y"] = centre[1] + k * scale * np.sin(a)
    return rows


def _fmu_run(eddy_fmu: Path, start: dict, step: float, stop: float, scale: float, centre: tuple[float, float]
             ) -> np.ndarray:
    times = np.arange(0.0, stop + step / 2, step)
    result = fmpy.simulate_fmu(str(eddy_fmu), start_values=start, step_size=step, output_interval=step,
                               stop_time=stop, input=_probe_inputs(times, scale, centre), output=OUTPUTS,
                               validate=False)
    return np.column_stack([result[n] for n in ["time", *OUTPUTS]])


def _master_run(system: Path, steps: int) -> np.ndarray:
    sys.path.insert(0, str(ROOT))
    from seaair.orchestrator.simulate import build_master, output_names, simulate

    sets = {f"eddy.{k}": v for k, v in REALISTIC.items()}
    sets.update({"usv_0.x0": 7811.0, "usv_0.y0": 20090.0, "usv_0.psi0": -0.3708, "usv_1.x0": 15978.0,
                 "usv_1.y0": 31393.0, "usv_1.psi0": -0.4708, "usv_2.x0": 26757.0, "usv_2.y0": 41672.0,
                 "usv_2.psi0": -0.5708, "uav_0.x0": 60000.0, "uav_0.y0": 60000.0, "uav_0.launch": True})
    master, _ = build_master(system, step_size=10.0, stop_time=10.0 * steps, sets=sets)
    names = [f"eddy.{n}" for n in OUTPUTS] + [n for n in output_names(master, True)[0] if not n.startswith("eddy.")]
    rows: list[list[float]] = []
    try:
        simulate(master, names, lambda t, v: rows.append([t, *v.tolist()]))
    finally:
        master.close()
    return np.array(rows)


def golden_runs(eddy_fmu: Path, system: Path | None, extra: dict | None = None) -> dict[str, np.ndarray]:
    """The runs by name; `extra` start values for the FMU-alone runs (Eddy128's n_probes = 8), no system run
    when `system` is None."""
    extra = extra or {}
    runs = {
        "realistic": _fmu_run(eddy_fmu, {**REALISTIC, **extra}, 10.0, 600.0, 6000.0, (0.0, 0.0)),
        "paper": _fmu_run(eddy_fmu, {**PAPER, **extra}, 1.0, 60.0, 35.0, (300.0, 200.0)),
    }
    if system is not None:
        runs["rendezvous"] = _master_run(system, 60)
    return runs


def platform_key() -> str:
    """Where bit-for-bit holds: the same machine type and C library (libm's exp, sin, ... are the C library's)."""
    return f"{platform.machine()} {'-'.join(platform.libc_ver())}"


if __name__ == "__main__":
    runs = golden_runs(ROOT / "scenarios/systems/resources/Eddy.fmu", ROOT / "scenarios/systems/rendezvous.ssd")
    GOLDEN.parent.mkdir(exist_ok=True)
    np.savez_compressed(GOLDEN, platform=np.array(platform_key()), **runs)
    print(GOLDEN, {k: v.shape for k, v in runs.items()}, GOLDEN.stat().st_size, "bytes")
