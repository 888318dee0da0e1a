"""Eddy: temperature profiles, their gradients, the geostrophic swirl, drift and sensor noise."""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_helpers import fmu_instance

NPROBE = 8
FIELDS = ["T", "T_true", "dTdx", "dTdy", "u", "v"]


def sample(eddy, points) -> dict[str, np.ndarray]:
    """Every output field at the given (x, y) points, eight probes at a time, at the eddy's current time."""
    out: dict[str, list[float]] = {f: [] for f in FIELDS}
    points = [tuple(map(float, p)) for p in points]
    for i in range(0, len(points), NPROBE):
        chunk = points[i:i + NPROBE]
        eddy.set({f"probe[{k + 1}].{axis}": p[j] for k, p in enumerate(chunk) for j, axis in enumerate("xy")})
        names = [f"probe[{k + 1}].{f}" for f in FIELDS for k in range(len(chunk))]
        values = eddy.get(names)
        for n, f in enumerate(FIELDS):
            out[f].extend(values[n * len(chunk):(n + 1) * len(chunk)])
    return {f: np.array(v) for f, v in out.items()}


def test_linear_profile_is_15_degC_at_the_centre_and_10_degC_on_the_300_by_150_m_ellipse(eddy_fmu):
    angles = np.linspace(0.0, 2 * math.pi, 7, endpoint=False) + 0.1
    ellipse = [(300 + 300 * math.cos(a), 200 + 150 * math.sin(a)) for a in angles]
    with fmu_instance(eddy_fmu) as eddy:  # defaults: the paper's eddy
        centre = sample(eddy, [(300.0, 200.0)])
        edge = sample(eddy, ellipse)
        halfway = sample(eddy, [(300 + 150 * math.cos(a), 200 + 75 * math.sin(a)) for a in angles])
    assert centre["T_true"][0] == pytest.approx(15.0, abs=1e-12)
    assert np.allclose(edge["T_true"], 10.0, atol=1e-12)
    assert np.allclose(halfway["T_true"], 12.5, atol=1e-12)  # linear in the elliptic radius
    assert np.array_equal(edge["T"], edge["T_true"])  # no noise by default


GRADIENT_CASES = {
    "paper-cone": {},
    "gaussian": {"profile": 2, "dT": 2.0, "T_bg": 20.0},
    "gaussian-rotated-wiggled-sloped": {
        "profile": 2, "dT": -1.5, "T_bg": 18.0, "a": 250.0, "b": 120.0, "theta": 0.6, "wiggle_amp": 0.3,
        "wiggle_mode": 3, "wiggle_omega": 0.01, "dTdy_bg": 0.002, "drift_u": -0.05, "drift_v": 0.02,
    },
}


@pytest.mark.parametrize("params", GRADIENT_CASES.values(), ids=GRADIENT_CASES.keys())
def test_temperature_gradient_matches_central_differences_of_T_true(eddy_fmu, params):
    h = 1e-3
    rng = np.random.default_rng(3)
    points = rng.uniform([0.0, 0.0], [600.0, 400.0], size=(12, 2))
    offsets = np.array([(h, 0.0), (-h, 0.0), (0.0, h), (0.0, -h)])
    with fmu_instance(eddy_fmu, params) as eddy:
        eddy.step(37.0)  # at t > 0: drift and wiggle phase have moved on
        for x, y in points:
            at = sample(eddy, [(x, y)])
            near = sample(eddy, [(x + dx, y + dy) for dx, dy in offsets])["T_true"]
            fd_x, fd_y = (near[0] - near[1]) / (2 * h), (near[2] - near[3]) / (2 * h)
            scale = math.hypot(fd_x, fd_y)
            assert at["dTdx"][0] == pytest.approx(fd_x, rel=1e-5, abs=1e-7 * scale), (x, y)
            assert at["dTdy"][0] == pytest.approx(fd_y, rel=1e-5, abs=1e-7 * scale), (x, y)


SWIRL = {"profile": 2, "a": 200.0, "b": 200.0}  # circular, L = 200 m
L = 200.0


def _ring(radius: float, n: int = 16) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float]]]:
    phi = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    dx, dy = radius * np.cos(phi), radius * np.sin(phi)
    return dx, dy, [(300 + a, 200 + b) for a, b in zip(dx, dy, strict=True)]


@pytest.mark.parametrize("v_max", [0.3, -0.3])
def test_swirl_is_zero_at_the_centre_and_peaks_at_L_over_sqrt2_with_speed_v_max(eddy_fmu, v_max):
    radii = np.linspace(0.0, 3 * L, 601)
    with fmu_instance(eddy_fmu, {**SWIRL, "v_max": v_max}) as eddy:
        line = sample(eddy, [(300 + r * math.cos(0.7), 200 + r * math.sin(0.7)) for r in radii])
        peak = sample(eddy, _ring(L / math.sqrt(2))[2])
    speed = np.hypot(line["u"], line["v"])
    assert speed[0] == 0.0
    assert radii[np.argmax(speed)] == pytest.approx(L / math.sqrt(2), abs=radii[1])
    assert np.allclose(np.hypot(peak["u"], peak["v"]), abs(v_max), rtol=1e-12)
    assert np.max(speed) <= abs(v_max) * (1 + 1e-12)


@pytest.mark.parametrize(("v_max", "sense"), [(0.3, 1.0), (-0.3, -1.0)], ids=["ccw", "cw"])
def test_swirl_turns_counter_clockwise_for_positive_v_max_and_clockwise_for_negative(eddy_fmu, v_max, sense):
    with fmu_instance(eddy_fmu, {**SWIRL, "v_max": v_max}) as eddy:
        for radius in (20.0, L / math.sqrt(2), 2 * L):
            dx, dy, points = _ring(radius)
            flow = sample(eddy, points)
            azimuthal = (dx * flow["v"] - dy * flow["u"]) / radius
            radial = (dx * flow["u"] + dy * flow["v"]) / radius
            assert np.all(sense * azimuthal > 0)
            assert np.allclose(radial, 0.0, atol=1e-15)


@pytest.mark.parametrize("params", [SWIRL, {**GRADIENT_CASES["gaussian-rotated-wiggled-sloped"]}],
                         ids=["circular", "rotated-wiggled-ellipse"])
def test_swirl_is_divergence_free(eddy_fmu, params):
    h = 1e-2
    rng = np.random.default_rng(5)
    points = rng.uniform([0.0, 0.0], [600.0, 400.0], size=(10, 2))
    with fmu_instance(eddy_fmu, {**params, "v_max": 0.4}) as eddy:
        eddy.step(11.0)
        for x, y in points:
            near = sample(eddy, [(x + h, y), (x - h, y), (x, y + h), (x, y - h)])
            du_dx = (near["u"][0] - near["u"][1]) / (2 * h)
            dv_dy = (near["v"][2] - near["v"][3]) / (2 * h)
            assert abs(du_dx + dv_dy) <= 1e-6 * (abs(du_dx) + abs(dv_dy)) + 1e-12, (x, y)


def test_drift_moves_the_centre_by_drift_times_time(eddy_fmu):
    drift_u, drift_v = -0.05, 0.02  # westward and slightly north
    with fmu_instance(eddy_fmu, {"drift_u": drift_u, "drift_v": drift_v}) as eddy:
        run = eddy.record(["centre_x", "centre_y"], 100, 10.0)
        moved = sample(eddy, [(run["centre_x"][-1], run["centre_y"][-1]), (300.0, 200.0)])
    assert np.allclose(run["centre_x"], 300.0 + drift_u * run["time"], rtol=0, atol=1e-9)
    assert np.allclose(run["centre_y"], 200.0 + drift_v * run["time"], rtol=0, atol=1e-9)
    assert moved["T_true"][0] == pytest.approx(15.0, abs=1e-9)  # the core went with the centre
    assert moved["T_true"][1] < 15.0


def _measure_noise(eddy_fmu, params, steps=2000, h=1.0) -> tuple[np.ndarray, np.ndarray]:
    """Measured and true temperature at eight fixed probes, sampled once a second."""
    points = [(150.0 + 40 * k, 180.0 + 5 * k) for k in range(NPROBE)]
    start = {**params}
    for k, (x, y) in enumerate(points, start=1):
        start.update({f"probe[{k}].x": x, f"probe[{k}].y": y})
    names = [f"probe[{k + 1}].T" for k in range(NPROBE)] + [f"probe[{k + 1}].T_true" for k in range(NPROBE)]
    with fmu_instance(eddy_fmu, start) as eddy:
        run = eddy.record(names, steps, h)
    measured = np.column_stack([run[n] for n in names[:NPROBE]])
    true = np.column_stack([run[n] for n in names[NPROBE:]])
    return measured, true


def test_measured_temperature_has_the_configured_noise_std_around_T_true(eddy_fmu):
    sigma = math.sqrt(0.5)  # the paper's noise variance 0.5 degC^2
    measured, true = _measure_noise(eddy_fmu, {"noise_std": sigma, "seed": 11})
    noise = measured - true
    assert noise.std() == pytest.approx(sigma, rel=0.03)
    assert abs(noise.mean()) < 0.03  # about 5 standard errors of the mean
    assert abs(np.corrcoef(noise[:, 0], noise[:, 1])[0, 1]) < 0.08  # probes draw independently
    assert abs(np.corrcoef(noise[:-1, 0], noise[1:, 0])[0, 1]) < 0.08  # and so do successive samples


def test_noise_is_reproducible_by_seed_and_differs_for_another_seed(eddy_fmu):
    first, _ = _measure_noise(eddy_fmu, {"noise_std": 0.7, "seed": 42}, steps=200)
    again, _ = _measure_noise(eddy_fmu, {"noise_std": 0.7, "seed": 42}, steps=200)
    other, _ = _measure_noise(eddy_fmu, {"noise_std": 0.7, "seed": 43}, steps=200)
    assert np.array_equal(first, again)
    assert not np.any(first == other)


def test_a_measurement_depends_only_on_when_and_where_it_is_taken(eddy_fmu):
    coarse, _ = _measure_noise(eddy_fmu, {"noise_std": 0.7}, steps=50, h=2.0)
    fine, _ = _measure_noise(eddy_fmu, {"noise_std": 0.7}, steps=100, h=1.0)
    assert np.array_equal(coarse, fine[::2])


def test_zero_noise_std_measures_T_true_exactly(eddy_fmu):
    measured, true = _measure_noise(eddy_fmu, {"noise_std": 0.0, "drift_u": 0.1}, steps=100)
    assert np.array_equal(measured, true)
