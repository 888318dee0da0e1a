"""The Eddy model's probes: Eddy.fmu (8 declared) gives bit for bit what it gave before the probe count became a
parameter; Eddy128.fmu (128 declared) evaluates its first n_probes at every step and any other probe only when
its position is set, so a step costs what the probes in use cost."""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from eddy_golden import GOLDEN, golden_runs, platform_key
from fmpy.fmi1 import FMICallException
from fmu_helpers import FMI2_ERROR, fmu_instance

from seaair.orchestrator.master import ComponentSpec, Master

FIELDS = ("T", "T_true", "dTdx", "dTdy", "u", "v")
DRIFTING = {"profile": 2, "x0": 0.0, "y0": 0.0, "a": 50000.0, "b": 40000.0, "theta": 0.3, "dT": 2.0, "T_bg": 18.0,
            "v_max": -0.3, "drift_u": -0.5, "drift_v": -0.1, "wiggle_amp": 0.05, "wiggle_mode": 3,
            "wiggle_omega": 3.6e-4, "noise_std": 0.05, "seed": 3}


def outputs(i: int) -> list[str]:
    return [f"probe[{i}].{f}" for f in FIELDS]


def placements(n: int, seed: int = 0) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-60000.0, 60000.0, size=(n, 2))
    return {f"probe[{i + 1}].{c}": float(xy[i, j]) for i in range(n) for j, c in enumerate("xy")}


def assert_same_runs(runs: dict[str, np.ndarray], golden, columns: slice = slice(None)) -> None:
    exact = str(golden["platform"]) == platform_key()  # libm's bits are the C library's
    for name, run in runs.items():
        want = golden[name][:, columns]
        got = run[:, columns]
        assert got.shape == want.shape, name
        if exact:
            differ = np.argwhere(got.view(np.uint64) != want.view(np.uint64))
            assert len(differ) == 0, f"{name}: {len(differ)} values differ, first at (row, column) {differ[0]}"
        else:
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15, err_msg=name)


# ---- the shipped FMU is unchanged ---------------------------------------------------------------------------


def test_shipped_8_probe_eddy_gives_bit_for_bit_the_outputs_recorded_before(eddy_fmu):
    """fmpy's simulate_fmu (inputs set before each step) on the paper's and the drifting eddy, and the Master on
    the shipped rendezvous system (positions set after each step): every output of every step."""
    assert_same_runs(golden_runs(eddy_fmu, ROOT / "scenarios" / "systems" / "rendezvous.ssd"), np.load(GOLDEN))


def test_eddy128_using_8_probes_gives_the_same_outputs_as_eddy(eddy128_fmu):
    assert_same_runs(golden_runs(eddy128_fmu, None, {"n_probes": 8}), np.load(GOLDEN))


def test_eddy_declares_what_it_did_and_n_probes_last(eddy_fmu, eddy128_fmu):
    import fmpy

    small, big = (fmpy.read_model_description(str(f)) for f in (eddy_fmu, eddy128_fmu))
    names = [v.name for v in small.modelVariables]
    assert names[-1] == "n_probes" and small.modelVariables[-1].valueReference == len(names) - 1
    # every other variable where it was: 19 parameters, 8 probes' inputs and outputs, the centre
    assert [v.valueReference for v in small.modelVariables[:-1]] == list(range(len(names) - 1))
    assert names[19:21] == ["probe[1].x", "probe[1].y"] and names[-3:-1] == ["centre_x", "centre_y"]
    assert len(names) - 1 == 19 + 8 * 8 + 2
    n = {m.modelName: next(v for v in m.modelVariables if v.name == "n_probes") for m in (small, big)}
    assert (n["Eddy"].start, n["Eddy"].max, n["Eddy128"].start, n["Eddy128"].max) == ("8", "8", "128", "128")
    assert [v.name for v in big.modelVariables if not v.name.startswith("probe[")] == \
        [v for v in names if not v.startswith("probe[")]
    assert sum(v.name.endswith("].T_true") for v in big.modelVariables) == 128
    assert small.guid != big.guid


# ---- probes in use and probes beyond them ------------------------------------------------------------------


def test_probes_beyond_n_probes_hold_their_sample_and_are_evaluated_when_placed(eddy128_fmu):
    place = placements(128)
    with fmu_instance(eddy128_fmu, {**DRIFTING, "n_probes": 10}) as part, \
            fmu_instance(eddy128_fmu, DRIFTING) as full:
        for inst in (part, full):
            inst.set(place)
        every = [n for i in range(1, 129) for n in outputs(i)]
        at_start = part.get(every)
        assert at_start == full.get(every)  # placed: every probe evaluated, at t = 0
        for inst in (part, full):
            inst.step(60.0)
        now_part, now_full = (dict(zip(every, inst.get(every), strict=True)) for inst in (part, full))
        held = dict(zip(every, at_start, strict=True))
        for i in range(1, 129):
            for name in outputs(i):
                if i <= 10:  # in use: follows time, as with all 128 in use
                    assert now_part[name] == now_full[name], name
                else:  # beyond: the sample it was placed for, though the eddy drifted on
                    assert now_part[name] == held[name], name
        assert all(now_part[f"probe[{i}].T_true"] != now_full[f"probe[{i}].T_true"] for i in range(11, 129))
        # placed again, even at the same position: evaluated at the FMU's time now
        part.set({"probe[50].x": place["probe[50].x"], "probe[90].y": place["probe[90].y"] + 1.0})
        full.set({"probe[90].y": place["probe[90].y"] + 1.0})
        for i in (50, 90):
            assert part.get(outputs(i)) == full.get(outputs(i)), i
        assert part.get(outputs(51)) == [held[n] for n in outputs(51)]
        # the centre follows time whatever the probes do
        assert part.get(["centre_x", "centre_y"]) == [DRIFTING["drift_u"] * 60.0, DRIFTING["drift_v"] * 60.0]


def test_a_probe_never_placed_holds_the_sample_at_its_start_position_at_initialization(eddy128_fmu):
    with fmu_instance(eddy128_fmu, {**DRIFTING, "n_probes": 1}) as part, \
            fmu_instance(eddy128_fmu, {**DRIFTING, "n_probes": 128}) as full:
        want = full.get(outputs(128))
        part.step(100.0)
        assert part.get(outputs(128)) == want
        assert all(math.isfinite(v) for v in want)


def test_a_restored_state_keeps_which_probes_are_waiting_to_be_evaluated(eddy128_fmu):
    with fmu_instance(eddy128_fmu, {**DRIFTING, "n_probes": 4}) as eddy:
        eddy.step(10.0)
        saved = eddy.get_state()
        eddy.set({"probe[100].x": 1234.0})
        after_set = eddy.get(outputs(100))
        eddy.set_state(saved)
        before = eddy.get(outputs(100))
        assert before != after_set  # the restored instance has the old sample, not the one placed after
        eddy.set({"probe[100].x": 1234.0})
        assert eddy.get(outputs(100)) == after_set
        eddy.free_state(saved)


def test_all_128_probes_give_the_field_the_8_probe_eddy_gives(eddy_fmu, eddy128_fmu):
    place = placements(128, seed=1)
    with fmu_instance(eddy128_fmu, DRIFTING) as big, fmu_instance(eddy_fmu, DRIFTING) as small:
        big.step(30.0)
        small.step(30.0)
        big.set(place)
        for start in range(0, 128, 8):
            small.set({f"probe[{k + 1}].{c}": place[f"probe[{start + k + 1}].{c}"] for k in range(8) for c in "xy"})
            for k in range(8):
                ours = dict(zip(FIELDS, big.get(outputs(start + k + 1)), strict=True))
                theirs = dict(zip(FIELDS, small.get(outputs(k + 1)), strict=True))
                assert ours.pop("T") != theirs.pop("T") or start == 0  # the noise is keyed by the probe
                assert ours == theirs


@pytest.mark.parametrize("n", [0, 129, -3])
def test_n_probes_outside_1_to_128_is_refused_naming_the_range(eddy128_fmu, n):
    with fmu_instance(eddy128_fmu, initialize=False) as eddy:
        with pytest.raises(FMICallException) as raised:
            eddy.set({"n_probes": n})
        assert raised.value.status == FMI2_ERROR
        assert "n_probes" in eddy.errors()[-1] and "[1, 128]" in eddy.errors()[-1]


def test_n_probes_is_fixed_after_initialization(eddy128_fmu):
    with fmu_instance(eddy128_fmu) as eddy:
        with pytest.raises(FMICallException):
            eddy.set({"n_probes": 3})
        assert "fixed after initialization" in eddy.errors()[-1]


def _ns_per_step(fmu: Path, n_probes: int | None, steps: int = 3000) -> float:
    params = dict(DRIFTING) if n_probes is None else {**DRIFTING, "n_probes": n_probes}
    m = Master([ComponentSpec("eddy", fmu, params)], step_size=1.0, start_time=0.0, stop_time=1e7)
    try:
        m.start()
        loop = m.native_loop()
        step = loop.do_steps if loop is not None else (lambda k: [m.step() for _ in range(k)])
        best = math.inf
        for _ in range(5):
            t = time.perf_counter()
            step(steps)
            best = min(best, time.perf_counter() - t)
        return best / steps * 1e9
    finally:
        m.close()


@pytest.mark.skipif(sys.platform != "linux", reason="timing bounds measured on Linux")
def test_a_step_costs_what_the_probes_in_use_cost(eddy_fmu, eddy128_fmu):
    """Measured here: Eddy ~1.1 us a step, Eddy128 with 8 probes in use ~1.6 us (a fixed ~0.5 us for copying and
    checking the bigger model), 128 in use ~16 us (~120 ns a probe). Bounds are loose for a loaded machine."""
    eddy8 = _ns_per_step(eddy_fmu, None)
    big8, big128 = _ns_per_step(eddy128_fmu, 8), _ns_per_step(eddy128_fmu, 128)
    assert big128 > 4 * big8, (big8, big128)
    assert big8 < 3 * eddy8, (eddy8, big8)
