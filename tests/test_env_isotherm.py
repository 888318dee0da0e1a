"""Mission 1 (orchestrator.envs.isotherm): the paper's reward and observation (eqs. 13, 18-19) against a
hand computation, the ground-truth metrics on a path along the true isotherm, the contour baseline's lap,
termination versus truncation, and the `back` action."""
from __future__ import annotations

import math

import numpy as np
import pytest

from seaair.orchestrator.envs import make
from seaair.orchestrator.scenario import load_scenario

# The paper replica's eddy (scenarios/isotherm-paper.toml, the Eddy FMU's defaults): centre (300, 200) m,
# semi-axes 300 m x 150 m, 15 degC at the centre falling linearly to 10 degC on the ellipse.
CX, CY, A, B = 300.0, 200.0, 300.0, 150.0
T_ISO = 10.0
SPEED = 1.5


def ramanujan_perimeter(a: float, b: float) -> float:
    h = ((a - b) / (a + b)) ** 2
    return math.pi * (a + b) * (1.0 + 3.0 * h / (10.0 + math.sqrt(4.0 - 3.0 * h)))


def rho(x: float, y: float) -> float:
    """Elliptic radius: 1 on the 10 degC isotherm."""
    return math.hypot((x - CX) / A, (y - CY) / B)


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def act(a: float) -> dict[str, np.ndarray]:
    return {"usv_0": np.array([a], dtype=np.float32)}


def on_the_ellipse(direction: str, **overrides) -> dict:
    """Start at the ellipse's east vertex, heading along it (north for ccw, south for cw)."""
    return {"eddy.noise_std": 0.0, "usv_0.x0": CX + A, "usv_0.y0": CY,
            "usv_0.psi0": math.pi / 2 if direction == "ccw" else -math.pi / 2, **overrides}


def truth(env, T_target: float, direction: int, lookahead: float):
    """Cross-track distance, tangent and line-of-sight heading from the eddy's true field at the USV,
    written out here from the definitions (warm core: the outward normal is minus the gradient)."""
    p = env.probe_state()["usv_0"]
    g = math.hypot(p["dTdx"], p["dTdy"])
    nx, ny = -p["dTdx"] / g, -p["dTdy"] / g
    tx, ty = -direction * ny, direction * nx  # the normal turned +90 deg (ccw) or -90 deg (cw)
    tangent = math.atan2(ty, tx)
    e = (p["T_true"] - T_target) / g  # positive on the core side
    los = tangent + direction * math.atan(-e / lookahead)
    return e, tangent, los


# ---- the paper's reward and observation -------------------------------------------------------------


def test_paper_reward_and_observation_match_a_hand_computation():
    """Eq. 13: s = {theta_t, K_t}; eqs. 18-19: r = r_arrive if |T_mean - T_target| <= K_goal, else
    w1 (theta_t - theta_{t-1}) - w2 |K_t - K_{t-1}|; recomputed from the true field (env.probe_state()),
    the heading and the decision's mean temperature (infos), on a scripted run through the isotherm."""
    w1, w2, r_arrive, K_goal, lookahead = 0.7, 0.3, 2.0, 0.1, 30.0
    env = make(load_scenario("isotherm-paper", {"duration": 60.0}), observation="paper", reward="paper",
               w1=w1, w2=w2, r_arrive=r_arrive, K_goal=K_goal, lookahead_m=lookahead)
    T_lo, T_hi = T_ISO - 5.0, T_ISO + 5.0  # T_range's default: T_target -/+ 5 T_scale

    def theta_K(obs, info):
        _, _, los = truth(env, T_ISO, +1, lookahead)
        theta = wrap(los - info["sensor"]["psi"]) / math.pi
        K = min(max((info["sensor"]["T_mean"] - T_lo) / (T_hi - T_lo), 0.0), 1.0)
        assert obs[0] == pytest.approx(theta, abs=1e-6) and obs[1] == pytest.approx(K, abs=1e-6)
        return theta, K

    obs, infos = env.reset(seed=1)
    theta_prev, K_prev = theta_K(obs["usv_0"], infos["usv_0"])
    script = [0.0] * 20 + [0.4] * 3 + [0.0] * 15 + [-0.5] * 2 + [0.1] * 20
    branches = {"arrive": 0, "direction": 0}
    for a in script:
        obs, rew, term, trunc, infos = env.step(act(a))
        info = infos["usv_0"]
        theta, K = theta_K(obs["usv_0"], info)
        if abs(info["sensor"]["T_mean"] - info["sensor"]["T_target"]) <= K_goal:
            expected, branch = r_arrive, "arrive"
        else:
            expected, branch = w1 * (theta - theta_prev) - w2 * abs(K - K_prev), "direction"
        assert rew["usv_0"] == pytest.approx(expected, abs=1e-12), (env.master.time, branch)
        branches[branch] += 1
        theta_prev, K_prev = theta, K
        if not env.agents:
            break
    assert env.master.time == 60.0
    assert branches["arrive"] >= 3 and branches["direction"] >= 30, branches
    env.close()


def test_target_start_is_the_true_temperature_at_the_start():
    env = make(load_scenario("isotherm-paper", {"duration": 5.0}), T_target="start")
    _, infos = env.reset(seed=0)
    x0, y0 = 220.0, 20.0  # the scenario's start
    assert infos["usv_0"]["sensor"]["T_target"] == pytest.approx(15.0 - 5.0 * rho(x0, y0), abs=1e-9)
    assert infos["usv_0"]["cross_track_m"] == 0.0
    env.close()


# ---- metrics on a path along the true isotherm ------------------------------------------------------


@pytest.mark.parametrize("direction", ["ccw", "cw"])
def test_metrics_on_the_true_isotherm(direction):
    """A ground-truth controller (tangent plus a small line-of-sight correction, from the true gradient)
    sails exactly one circumference of the 10 degC ellipse: about zero cross-track error and one lap."""
    duration = round(ramanujan_perimeter(A, B) / SPEED, 1)
    sc = load_scenario("isotherm-paper", {"duration": duration, **on_the_ellipse(direction)})
    env = make(sc, observation="paper", direction=direction)
    d = 1 if direction == "ccw" else -1
    obs, infos = env.reset(seed=0)
    assert infos["usv_0"]["cross_track_m"] == pytest.approx(0.0, abs=1e-9)
    while env.agents:
        _, _, los = truth(env, T_ISO, d, lookahead=3.0)
        turn = wrap(los - infos["usv_0"]["sensor"]["psi"])
        # the env turns the heading by a * 60 deg in the commanded direction
        a = float(np.clip(d * turn / math.radians(60.0), -1.0, 1.0))
        obs, rew, term, trunc, infos = env.step(act(a))
    m = infos["usv_0"]["metrics"]
    assert m["cross_track_mean_m"] < 0.5 and m["cross_track_max_m"] < 1.0
    assert m["laps"] == pytest.approx(1.0, abs=0.03)
    assert m["within_tolerance_frac"] == 1.0
    assert m["acquire_time_s"] == sc.mission["control_period"]  # on the isotherm from the first decision
    assert m["energy_wh"] > 0
    assert infos["usv_0"]["episode_metrics"] == m  # one USV: the episode's mean is its own
    # independently of the env's first-order cross-track: the path stays on the ellipse
    path = env.paths["usv_0"]
    assert len(path) == math.ceil(duration) + 1
    assert max(abs(rho(x, y) - 1.0) for x, y in path) * B < 1.0
    env.close()


# ---- the contour baseline ---------------------------------------------------------------------------


def test_contour_baseline_acquires_and_laps_the_isotherm():
    """The gradient-free contour tracker, noise-free, from the scenario's start: acquires the 10 degC
    isotherm and completes a lap within the scenario's 1200 s."""
    from seaair.agents.policy import load_policy

    env = make(load_scenario("isotherm-paper", {"eddy.noise_std": 0.0}))
    policy = load_policy("contour", env)
    policy.reset(env)
    obs, infos = env.reset(seed=0)
    while env.agents:
        obs, rew, term, trunc, infos = env.step(policy.act(obs, infos))
    m = infos["usv_0"]["metrics"]
    assert math.isfinite(m["acquire_time_s"]), m
    assert m["laps"] >= 1.0, m
    assert m["cross_track_mean_m"] < env.settings.tolerance_m, m
    env.close()


def test_the_shaped_rewards_cross_track_penalty_is_track_penalty_times_the_error_in_tolerances():
    """Two runs that differ only in track_penalty differ in reward by exactly the penalty's change times
    min(|e| / tolerance, 10), e the true cross-track distance after the decision."""
    runs = []
    for weight in (0.05, 1.0):
        env = make(load_scenario("isotherm-paper", {"eddy.noise_std": 0.0, "duration": 20.0}), reward="shaped",
                   track_penalty=weight)
        env.reset(seed=0)
        steps = []
        while env.agents:
            _, rew, _, _, infos = env.step(act(0.3))
            steps.append((rew["usv_0"], infos["usv_0"]["cross_track_m"]))
        runs.append(steps)
        tol = env.settings.tolerance_m
        env.close()
    for (r_low, e), (r_high, e2) in zip(*runs):
        assert e == e2
        assert r_low - r_high == pytest.approx(0.95 * min(abs(e) / tol, 10.0), rel=1e-12)


# ---- every episode counts ----------------------------------------------------------------------------


def test_a_usv_that_never_acquires_counts_with_its_whole_episode_and_as_lost():
    """Holding a heading away from the isotherm never acquires it: the episode's cross-track mean is its mean
    over the whole episode (not left out), and the evaluation counts it as not acquired and lost."""
    from seaair.agents.evaluate import aggregate, run_episode

    class Hold:
        def reset(self, env):
            pass

        def act(self, observations, infos):
            return {a: np.zeros(1, dtype=np.float32) for a in observations}

    env = make(load_scenario("isotherm-paper", {"eddy.noise_std": 0.0, "usv_0.psi0": math.pi, "duration": 60.0}))
    run = run_episode(env, Hold(), seed=0)
    env.close()
    assert run["acquired"] == 0.0 and run["acquire_time_s"] is None and run["lost"] == 1.0
    assert run["cross_track_mean_m"] > env.settings.tolerance_m  # the mean over all 60 decisions
    assert run["within_tolerance_frac"] == 0.0
    good = {**run, "acquired": 1.0, "acquire_time_s": 5.0, "lost": 0.0, "cross_track_mean_m": 1.0}
    summary = aggregate([run, good])
    assert summary["cross_track_mean_m"] == pytest.approx((run["cross_track_mean_m"] + 1.0) / 2)
    assert summary["cross_track_mean_worst_m"] == run["cross_track_mean_m"]
    assert (summary["acquired_frac"], summary["lost_frac"]) == (0.5, 0.5)


# ---- termination and truncation ---------------------------------------------------------------------


@pytest.mark.parametrize("duration,decisions", [(12.0, 12), (10.5, 11)])
def test_truncation_only_at_the_duration(duration, decisions):
    env = make(load_scenario("isotherm-paper", {"duration": duration}))
    env.reset(seed=0)
    flags = []
    while env.agents:
        _, _, term, trunc, infos = env.step(act(0.0))
        flags.append((term["usv_0"], trunc["usv_0"]))
    assert flags == [(False, False)] * (decisions - 1) + [(False, True)]
    assert env.master.time == pytest.approx(duration)
    assert "metrics" in infos["usv_0"] and "episode_metrics" in infos["usv_0"]
    env.close()


def test_a_lost_usv_terminates_and_is_not_truncated():
    """lost_m: from the isotherm straight towards the centre, the USV ends its episode by termination once
    it is 20 m inside, long before the duration."""
    env = make(load_scenario("isotherm-paper", on_the_ellipse("ccw", **{"usv_0.psi0": math.pi})), lost_m=20.0)
    env.reset(seed=0)
    flags = []
    while env.agents:
        _, _, term, trunc, infos = env.step(act(0.0))
        flags.append((term["usv_0"], trunc["usv_0"]))
    assert flags[-1] == (True, False) and set(flags[:-1]) == {(False, False)}
    assert 10.0 < env.master.time < 30.0
    assert abs(infos["usv_0"]["cross_track_m"]) > 20.0
    assert [e[1] for e in env.pop_events()].count("lost") == 1
    assert env.agents == [] and "metrics" in infos["usv_0"]
    env.close()


# ---- back -------------------------------------------------------------------------------------------


def test_back_steers_to_the_last_arrival_and_hands_control_back():
    """After back_patience poor decisions the autopilot steers back to where the arrival condition last
    held, whatever the actions say, then hands control back (events `back` and `back_done`)."""
    over = on_the_ellipse("ccw", **{"usv_0.psi0": 0.0})  # on the isotherm, heading straight out of it

    def run(action_while_backing: float):
        env = make(load_scenario("isotherm-paper", {"duration": 40.0, **over}), reward="shaped", back=True,
                   back_patience=10, K_goal=0.02)
        env.reset(seed=0)
        log = []
        while env.agents:
            backing = env.backing["usv_0"]
            _, rew, _, _, infos = env.step(act(action_while_backing if backing else 0.0))
            target = env.back_target["usv_0"]
            x, y = infos["usv_0"]["position"]
            log.append((infos["usv_0"]["backing"], math.hypot(x - target[0], y - target[1]), (x, y),
                        [e[1] for e in env.pop_events()]))
        env.close()
        return log

    log = run(0.0)
    events = [name for *_, names in log for name in names]
    assert events[:3] == ["acquired", "back", "back_done"]
    start = next(i for i, (_, _, _, names) in enumerate(log) if "back" in names)
    end = next(i for i, (_, _, _, names) in enumerate(log) if "back_done" in names)
    assert log[start][1] > 10.0  # it had gone well away from the isotherm
    assert all(backing for backing, *_ in log[start:end]) and not log[end][0]
    assert log[end][1] <= 5.0  # back within tolerance_m of the target
    # while backing, the actions do not matter
    other = run(1.0)
    assert [p for _, _, p, _ in other[:end + 1]] == [p for _, _, p, _ in log[:end + 1]]
