"""Mission 2 (orchestrator.envs.rendezvous): the paper's rewards (eqs. 35-37) against a hand computation,
read USVs leaving `agents` for good, termination versus truncation, BeiDou short messages (observations
change only at message times, reports fit their bytes and decode within quantization) against ideal comms."""
from __future__ import annotations

import math

import numpy as np
import pytest

import seaair.orchestrator.envs.rendezvous as rendezvous
from seaair.orchestrator.envs import make
from seaair.orchestrator.envs.comms import REPORT, BeidouSchedule, Report, decode, encode
from seaair.orchestrator.scenario import load_scenario

UAV = "uav_0"
USVS = ["usv_0", "usv_1", "usv_2"]
LANDED = 4
# a USV's "full" observation with three USVs: distances, own along / cross, then these
UAV_ALONG, UAV_PHASE, UAV_SOC, AGE = 5, 8, 9, 11


def rdv(duration: float, **mission):
    return make(load_scenario("rendezvous-paper", {"duration": duration}), **mission)


def scripted(k: int, agents) -> dict[str, np.ndarray]:
    """Fixed actions: USVs hold their heading at a speed that cycles, the UAV's speed changes often."""
    uav_script = [0.0, 0.5, 0.5, -0.4, 1.0, 0.0]
    return {a: np.array([uav_script[k % 6]], np.float32) if a == UAV
            else np.array([0.0, 0.2 * (k % 3 - 1)], np.float32) for a in agents}


def distance(infos, u: str) -> float:
    s, v = infos[u]["state"], infos[UAV]["state"]
    return math.hypot(s["x"] - v["x"], s["y"] - v["y"])


def contour_episode(env, seed: int):
    """A whole episode under the paper's hybrid (contour heading + nominal speeds); per step the live agents
    before it, its (obs, rewards, terms, truncs, infos), the agents after it, and the events."""
    from seaair.agents.policy import load_policy

    policy = load_policy("contour", env)
    policy.reset(env)
    obs, infos = env.reset(seed=seed)
    log = []
    while env.agents:
        before = list(env.agents)
        out = env.step(policy.act(obs, infos))
        obs, infos = out[0], out[4]
        log.append((before, out, list(env.agents), env.pop_events()))
    return log


# ---- the paper's rewards ----------------------------------------------------------------------------


def test_paper_global_reward_matches_eq37():
    """Eq. 37 as printed: 1 while an unread USV is within d_max (or one was read in this decision), else
    -lambda1 * sum of the unread USVs' distances [km] - lambda2 * (V_t - V_{t-1}) [m/s]; recomputed from
    infos["state"] positions, shared by every live agent."""
    lam1, lam2, d_max = 0.3, 0.7, 10000.0
    env = rdv(14400.0, reward="paper", launch_time=0.0, d_max=d_max, comms="ideal", lambda1=lam1, lambda2=lam2)
    obs, infos = env.reset(seed=2)
    V_prev = infos[UAV]["state"]["V"]
    assert V_prev == 0.0  # on deck
    branches, k = {"converge": 0, "distance": 0}, 0
    while env.agents:
        live = list(env.agents)
        obs, rew, term, trunc, infos = env.step(scripted(k, live))
        k += 1
        assert set(rew) == set(live)
        present = [u for u in USVS if u in infos]
        unread = [u for u in present if infos[u]["data_left"] > 0]
        read_now = [u for u in present if infos[u]["data_left"] == 0]
        V = infos[UAV]["state"]["V"]
        if read_now or any(distance(infos, u) <= d_max for u in unread):
            expected, branch = 1.0, "converge"
        else:
            expected = -lam1 * sum(distance(infos, u) / 1000.0 for u in unread) - lam2 * (V - V_prev)
            branch = "distance"
        branches[branch] += 1
        for a in live:
            assert rew[a] == pytest.approx(expected, rel=1e-12, abs=1e-12), (env.master.time, a, branch)
        V_prev = V
    assert branches["converge"] >= 2 and branches["distance"] >= 20, branches
    env.close()


def test_shaped_reward_charges_cruise_energy_beyond_best_range():
    """efficiency_weight: between two wing-borne decisions, minus weight x (energy used - the same distance's
    energy at best-range speed) / battery; nothing on deck, in take-off or after landing. Compared with the
    same episode without the term."""
    w = 30.0
    envs = [rdv(7200.0, launch_time=0.0, control_period=120.0, d_max=10.0, comms="ideal", efficiency_weight=x)
            for x in (0.0, w)]
    for e in envs:
        e.reset(seed=1)
    prev = envs[1].uav_state()
    k, charged = 0, 0
    while envs[0].agents:
        live = list(envs[0].agents)
        (_, r0, *_), (_, r1, *_, infos) = (e.step(scripted(k, live)) for e in envs)
        k += 1
        st = infos[UAV]["state"]
        cruise = {prev["phase"], st["phase"]} <= {rendezvous.OUTBOUND, rendezvous.INBOUND}
        excess = (st["energy_used"] - prev["energy_used"]) - envs[1].wh_per_m * (st["distance"] - prev["distance"])
        expected = -w * excess / envs[1].E_bat if cruise else 0.0
        assert excess >= -1e-9 or not cruise  # best-range speed is the cheapest way to cover a distance
        for a in live:
            assert r1[a] - r0[a] == pytest.approx(expected, abs=1e-9), (envs[1].master.time, a)
        charged += cruise and excess > 1e-3
        prev = st
    assert charged >= 5  # the scripted speeds are off best range most of the time
    for e in envs:
        e.close()


def test_paper_local_reward_matches_eqs35_36():
    """Eqs. 35-36 per USV: 1 within d_max, else -lambda1 (d_t - d_{t-1}) [km] - lambda2 |V_t - V_{t-1}|;
    the UAV gets the mean over the unread USVs."""
    lam1, lam2, d_max = 0.5, 0.5, 10000.0
    env = rdv(14400.0, reward="paper-local", launch_time=0.0, d_max=d_max, comms="ideal", lambda1=lam1,
              lambda2=lam2)
    obs, infos = env.reset(seed=2)
    d_prev = {u: distance(infos, u) for u in USVS}
    V_prev = infos[UAV]["state"]["V"]
    k, converged = 0, 0
    while env.agents:
        live = list(env.agents)
        obs, rew, term, trunc, infos = env.step(scripted(k, live))
        k += 1
        V = infos[UAV]["state"]["V"]
        local = {}
        for u in [u for u in USVS if u in live]:
            d = distance(infos, u)
            local[u] = 1.0 if d <= d_max else -lam1 * (d - d_prev[u]) / 1000.0 - lam2 * abs(V - V_prev)
            converged += local[u] == 1.0
            assert rew[u] == pytest.approx(local[u], rel=1e-12, abs=1e-12), (env.master.time, u)
            d_prev[u] = d
        unread = [u for u in local if infos[u]["data_left"] > 0]
        expected_uav = float(np.mean([local[u] for u in unread])) if unread else 0.0
        assert rew[UAV] == pytest.approx(expected_uav, rel=1e-12, abs=1e-12), env.master.time
        V_prev = V
    assert converged >= 2
    env.close()


# ---- agents leave for good; termination versus truncation -------------------------------------------


def test_read_usvs_leave_and_never_return():
    """The paper's hybrid on rendezvous-paper with a 10 km radio: the USVs are read one by one (two on the
    way out, the third on the way back), each leaves `agents` at the decision it is read, terminated, and
    never comes back; the UAV lands before the duration, so nobody is ever truncated."""
    env = rdv(28800.0, d_max=10000.0)
    log = contour_episode(env, seed=3)
    gone: dict[str, int] = {}
    for i, (before, (obs, rew, term, trunc, infos), after, events) in enumerate(log):
        assert not any(trunc.values())
        assert set(obs) == set(rew) == set(term) == set(infos) == set(before)
        assert not (set(before) & set(gone)), f"a finished agent is back at decision {i}"
        read = {e[3]["agent"] for e in events if e[1] == "data_read"}
        landed = infos[UAV]["state"]["phase"] == LANDED
        for a in before:
            if a != UAV and not landed:
                assert term[a] == (a in read) == (infos[a]["data_left"] == 0.0)
        assert set(after) == {a for a in before if not term[a]}
        gone.update({a: i for a in before if term[a]})
    assert set(gone) == set(env.possible_agents)
    assert len({gone[u] for u in USVS}) == 3  # read at three different decisions
    assert max(gone[u] for u in USVS) < gone[UAV] == len(log) - 1
    m = log[-1][1][4][UAV]["episode_metrics"]
    assert m["success"] and m["usvs_read"] == 3 and m["uav_landed"]
    assert m["mission_time_s"] < env.scenario.duration
    env.close()


def test_uav_turns_back_once_all_are_read():
    env = rdv(28800.0, d_max=20000.0)
    log = contour_episode(env, seed=3)
    events = [e for *_, evs in log for e in evs]
    last_read = max(t for t, name, *_ in events if name == "data_read")
    turned = next(t for t, name, *_ in events if name == "turned_back")
    landed = next(t for t, name, *_ in events if name == "landed")
    assert last_read < turned <= last_read + 5.0 < landed
    m = log[-1][1][4][UAV]["episode_metrics"]
    assert m["success"] and m["uav_distance_km"] < 50.0  # a quarter of the round trip to range_out (100 km)
    env.close()


def test_truncation_only_at_the_duration():
    """An hour with the UAV still on deck: nothing ends before the last decision, which truncates all."""
    env = rdv(3600.0)
    env.reset(seed=0)
    flags = []
    while env.agents:
        live = list(env.agents)
        _, _, term, trunc, infos = env.step(scripted(0, live))
        flags.append((any(term.values()), [a for a in live if trunc[a]]))
    assert flags == [(False, [])] * 11 + [(False, env.possible_agents)]
    assert env.master.time == 3600.0 and infos[UAV]["state"]["phase"] == 0
    assert not infos[UAV]["episode_metrics"]["success"]
    env.close()


def test_read_then_truncated():
    """Read USVs terminate mid-episode; the rest are truncated at the duration, not terminated."""
    env = make(load_scenario("rendezvous-paper", {"duration": 3600.0}), control_period=120.0, launch_time=0.0,
               d_max=20000.0)
    log = contour_episode(env, seed=1)
    *middle, last = log
    terminated_mid = {a for _, (_, _, term, trunc, _), _, _ in middle for a in term if term[a]}
    assert terminated_mid and UAV not in terminated_mid
    assert not any(v for _, (_, _, _, trunc, _), _, _ in middle for v in trunc.values())
    _, (_, _, term, trunc, infos), _, _ = last
    assert not any(term.values()) and all(trunc.values())
    assert set(trunc) == set(env.possible_agents) - terminated_mid
    env.close()


# ---- communication ----------------------------------------------------------------------------------


def comms_run(comms: str, beidou_period: float):
    """Rendezvous-paper for 100 min with the UAV launched at once and nominal speeds; per decision the
    time, every agent's observation and infos."""
    env = rdv(6000.0, comms=comms, beidou_period=beidou_period, beidou_bytes=20, launch_time=0.0)
    obs, infos = env.reset(seed=4)
    steps = [(env.master.time, obs, infos)]
    while env.agents:
        obs, _, _, _, infos = env.step({a: np.array([0.0], np.float32) if a == UAV
                                        else np.array([0.0, 0.0], np.float32) for a in env.agents})
        steps.append((env.master.time, obs, infos))
    return env, steps


@pytest.mark.parametrize("period", [600.0, 1500.0])
def test_beidou_observations_change_only_at_message_times(period):
    env, steps = comms_run("beidou", period)
    schedule = BeidouSchedule(len(env.possible_agents), period)
    k_uav = env.possible_agents.index(UAV)
    index = {a: env.possible_agents.index(a) for a in env.possible_agents}
    changed_after_report = quiet = 0
    last_uav_report = None
    for (t0, obs0, _), (t1, obs1, infos1) in zip(steps, steps[1:]):
        uav_due = schedule.due(k_uav, t0, t1)
        for u in USVS:
            if u not in obs1 or u not in obs0:
                continue
            o0, o1 = obs0[u], obs1[u]
            uav_part = [UAV_ALONG, UAV_PHASE, UAV_SOC]
            if not uav_due:
                assert np.array_equal(o0[uav_part], o1[uav_part]), (u, t1)
                quiet += 1
            elif infos1[UAV]["state"]["phase"] in (2, 3):
                assert o0[UAV_ALONG] != o1[UAV_ALONG], (u, t1)
                changed_after_report += 1
            for j, other in enumerate(USVS):  # distance to another USV: its report and the UAV's
                if other != u and not uav_due and not schedule.due(index[other], t0, t1):
                    assert o0[j] == o1[j], (u, other, t1)
            rep = infos1[u]["knowledge"][UAV]
            if math.isnan(rep.x):  # nothing heard from the UAV yet: unknown, at the observation's limit
                assert o1[UAV_ALONG] == o1[AGE] == rendezvous.OBS_LIMIT
                continue
            assert rep.time <= t1 and (t1 - rep.time) < period
            assert o1[AGE] == pytest.approx((t1 - rep.time) / period, rel=1e-6)
        if uav_due:
            last_uav_report = infos1[USVS[0]]["knowledge"][UAV]
            assert schedule.due(k_uav, last_uav_report.time - 1.0, last_uav_report.time)
        elif last_uav_report is not None:
            assert infos1[USVS[0]]["knowledge"][UAV] == last_uav_report  # nothing new arrived
    assert quiet > 10 and changed_after_report > 5
    env.close()


def test_ideal_comms_change_every_decision_once_the_uav_flies():
    env, steps = comms_run("ideal", 600.0)
    flying = 0
    for (_, obs0, infos0), (t1, obs1, infos1) in zip(steps, steps[1:]):
        for u in USVS:
            if u not in obs1:
                continue
            assert obs1[u][AGE] == 0.0
            rep = infos1[u]["knowledge"][UAV]
            assert (rep.x, rep.y, rep.time) == (infos1[UAV]["state"]["x"], infos1[UAV]["state"]["y"], t1)
            if infos0[UAV]["state"]["phase"] in (2, 3):
                assert obs0[u][UAV_ALONG] != obs1[u][UAV_ALONG], (u, t1)
                flying += 1
    assert flying >= 3 * 15
    env.close()


def test_beidou_reports_fit_their_bytes_and_decode_within_quantization(monkeypatch):
    sent: list[tuple[Report, bytes, int]] = []

    def recording_encode(report, limit=70):
        data = encode(report, limit)
        sent.append((report, data, limit))
        return data

    monkeypatch.setattr(rendezvous, "encode", recording_encode)
    env, steps = comms_run("beidou", 600.0)
    assert len(sent) >= len(env.possible_agents) * 6000.0 / 600.0 - 4
    for report, data, limit in sent:
        assert limit == 20 and len(data) <= 20
        assert_decodes_within_quantization(report, decode(data))
    # what the receivers hold is exactly the decoded last report, never the sender's true state
    decoded = {}
    for report, data, _ in sent:
        decoded[report.agent] = decode(data)
    t_end, _, infos = steps[-1]
    for receiver in infos:
        for other, rep in infos[receiver]["knowledge"].items():
            if other != receiver:
                assert rep == decoded[env.possible_agents.index(other)]
    env.close()


def assert_decodes_within_quantization(r: Report, d: Report) -> None:
    assert d.agent == r.agent and d.phase == r.phase
    assert abs(d.time - r.time) <= 0.5
    for a, b in ((d.x, r.x), (d.y, r.y)):  # float32
        assert abs(a - b) <= abs(b) * 2.0**-23 + 1e-30
    assert abs(d.speed - r.speed) <= 0.005 + 1e-9  # cm/s
    assert abs(d.soc - r.soc) <= 0.005 + 1e-9  # percent
    assert abs(d.data_left - r.data_left) <= 0.005 + 1e-9


def test_encode_decode_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(500):
        r = Report(int(rng.integers(0, 4)), float(rng.uniform(0, 1e6)), float(rng.uniform(-2e5, 2e5)),
                   float(rng.uniform(-2e5, 2e5)), float(rng.uniform(0, 30)), int(rng.integers(0, 6)),
                   float(rng.uniform(0, 1)), float(rng.uniform(0, 1)))
        data = encode(r, 20)
        assert len(data) == REPORT.size <= 20
        assert_decodes_within_quantization(r, decode(data))
    with pytest.raises(ValueError, match="does not fit"):
        encode(Report(0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, 0.0), REPORT.size - 1)


def test_beidou_schedule_staggers_the_agents():
    s = BeidouSchedule(4, 600.0)
    sends = {k: [t for t in range(0, 1800) if s.due(k, t - 1 if t else -1.0, float(t))] for k in range(4)}
    assert sends == {0: [0, 600, 1200], 1: [150, 750, 1350], 2: [300, 900, 1500], 3: [450, 1050, 1650]}
    assert not s.due(3, 0.0, 449.0) and s.due(3, 0.0, 450.0) and not s.due(3, 450.0, 1049.0)


# ---- link-aware lower bounds (orchestrator.envs.bounds) ---------------------------------------------


def _still_usv_bounds(link_time: float, s0: float = 30_000.0, d_max: float = 5000.0, **kw):
    """One USV still on the course at along-course s0, a UAV of the default model with home at the start."""
    from seaair.orchestrator.envs.bounds import Aircraft, Course, Track, flight_bounds

    ac = Aircraft(V_min=12.0, V_max=28.0, a_max=1.0, mass=15.0, eta=0.7, c1=0.01125, c2=1800.0, E_vtol=20.0,
                  E_bat=kw.pop("E_bat", 600.0))
    course = Course((0.0, 0.0), 0.0, 100_000.0, (0.0, 0.0))
    t = np.arange(0.0, 20_000.0, 1.0)
    track = Track(t, np.full(t.size, s0), np.zeros(t.size), 2.5 + 5.0)
    return flight_bounds({"usv_0": track}, course=course, aircraft=ac, d_max=d_max, link_time=link_time,
                         t_out_earliest=kw.pop("t_out", 60.0), t_out_latest=kw.pop("t_out_latest", 1e9),
                         reserve=kw.pop("reserve", 0.1)), ac


def test_the_bound_of_a_still_usv_is_reaching_its_radio_circle_and_reading_at_v_min():
    b, ac = _still_usv_bounds(200.0)
    # the UAV enters the radio circle 5 km short of the USV (widened by the USV's reach in half a step) and
    # must fly 200 s at >= 12 m/s inside it: 2 (25 km - 3.75 m + 2.4 km) out and back
    assert b.distance_m == pytest.approx(2 * (25_000.0 - 3.75 + 2400.0))
    assert b.turn_m == pytest.approx(25_000.0 - 3.75 + 2400.0)
    assert b.energy_wh == pytest.approx(40.0 + ac.wh_per_m * b.distance_m)
    assert ac.wh_per_m == pytest.approx(2.5e-3)  # 2.5 Wh/km at best range


def test_the_bounds_grow_with_the_link_time():
    bounds = [_still_usv_bounds(L)[0] for L in (0.0, 100.0, 200.0, 400.0, 800.0)]
    dist, energy = [b.distance_m for b in bounds], [b.energy_wh for b in bounds]
    assert all(a < b for a, b in zip(dist, dist[1:])) and all(a < b for a, b in zip(energy, energy[1:]))
    assert dist[3] - dist[2] == pytest.approx(2 * 12.0 * 200.0)


def test_the_bound_counts_the_launch_when_the_take_off_cannot_wait():
    # taken off at 60 s at the latest and never slower than V_min, the UAV is past the USV's circle before
    # 2000 s; a USV that only arrives there then (its track starts at 2000 s) cannot be read on the way out
    from seaair.orchestrator.envs.bounds import Aircraft, Course, Track, flight_bounds

    ac = Aircraft(12.0, 28.0, 1.0, 15.0, 0.7, 0.01125, 1800.0, 20.0, 600.0)
    course = Course((0.0, 0.0), 0.0, 100_000.0, (0.0, 0.0))
    t = np.arange(2000.0, 9000.0, 1.0)
    track = Track(t, np.full(t.size, 10_000.0), np.zeros(t.size), 7.5)
    fixed = flight_bounds({"u": track}, course=course, aircraft=ac, d_max=5000.0, link_time=200.0,
                          t_out_earliest=60.0, t_out_latest=60.0, reserve=0.1)
    held = flight_bounds({"u": track}, course=course, aircraft=ac, d_max=5000.0, link_time=200.0,
                         t_out_earliest=60.0, t_out_latest=1e9, reserve=0.1)
    assert held.distance_m == pytest.approx(2 * (5000.0 - 3.75 + 2400.0))
    assert fixed.releases_m["u"] is None and fixed.distance_m > 4 * held.distance_m  # on to the reserve's turn
    assert flight_bounds({"u": track}, course=course, aircraft=ac, d_max=5000.0, link_time=200.0,
                         t_out_earliest=60.0, t_out_latest=60.0, reserve=None).distance_m == pytest.approx(200_000.0)


def _band_bounds(curve: np.ndarray, radius: float = 5000.0):
    """The bounds of one USV that may be anywhere on `curve` (x, y rows) at every time."""
    from seaair.orchestrator.envs.bounds import Aircraft, Course, band_reach, flight_bounds

    ac = Aircraft(12.0, 28.0, 1.0, 15.0, 0.7, 0.01125, 1800.0, 20.0, 600.0)
    course = Course((0.0, 0.0), 0.0, 100_000.0, (0.0, 0.0))
    times = np.arange(0.0, 20_000.0, 120.0)
    reach = band_reach(times, [[curve]] * times.size, course, radius)
    return flight_bounds({"u": reach}, course=course, aircraft=ac, d_max=radius, link_time=200.0,
                         t_out_earliest=60.0, t_out_latest=1e9, reserve=0.1)


def test_a_usv_anywhere_on_a_line_across_the_course_is_reached_first_at_the_radio_circle_round_the_crossing():
    across = np.column_stack([np.full(401, 30_000.0), np.linspace(-20_000.0, 20_000.0, 401)])  # 100 m apart
    b = _band_bounds(across)
    # as a still USV at the crossing (above), the radius widened by half a segment: 50 m
    assert b.turn_m == pytest.approx(30_000.0 - 5050.0 + 2400.0)


def test_a_usv_anywhere_on_a_slanted_line_is_reached_earlier_than_at_the_crossing():
    t = np.linspace(-20_000.0, 20_000.0, 401)
    slant = np.column_stack([30_000.0 + t * math.cos(math.radians(30)), t * math.sin(math.radians(30))])
    b = _band_bounds(slant)
    # the course is within 5 km of a line crossing it at 30 degrees over 5 km / sin 30 = 10 km either side
    assert b.turn_m == pytest.approx(30_000.0 - 5050.0 / math.sin(math.radians(30)) + 2400.0, abs=1.0)
    assert b.energy_wh < _band_bounds(np.array([[30_000.0, 0.0]])).energy_wh


def test_a_band_bound_is_below_the_bound_of_any_track_on_the_band():
    from seaair.orchestrator.envs.bounds import Aircraft, Course, Track, flight_bounds

    ac = Aircraft(12.0, 28.0, 1.0, 15.0, 0.7, 0.01125, 1800.0, 20.0, 600.0)
    course = Course((0.0, 0.0), 0.0, 100_000.0, (0.0, 0.0))
    ring = np.linspace(0, 2 * np.pi, 721)
    band = _band_bounds(np.column_stack([40_000.0 + 8000.0 * np.cos(ring), 8000.0 * np.sin(ring)]))
    t = np.arange(0.0, 20_000.0, 1.0)
    for phase in (0.5, 2.0, 3.0):  # a USV going round the circle at 2 m/s from three places
        a = phase + 2.0 * t / 8000.0
        track = Track(t, 40_000.0 + 8000.0 * np.cos(a), 8000.0 * np.sin(a), 7.5)
        own = flight_bounds({"u": track}, course=course, aircraft=ac, d_max=5000.0, link_time=200.0,
                            t_out_earliest=60.0, t_out_latest=1e9, reserve=0.1)
        assert band.energy_wh <= own.energy_wh and band.distance_m <= own.distance_m


@pytest.mark.parametrize("scenario,mission", [("rendezvous-paper", {}), ("rendezvous-paper", {"d_max": 2000.0}),
                                              ("rendezvous-paper", {"launch_time": 7200.0}),
                                              ("rendezvous-eddy", {}), ("rendezvous-eddy", {"d_max": 3000.0})])
def test_the_bounds_are_below_what_the_planner_flies(scenario, mission):
    from seaair.agents.evaluate import run_episode
    from seaair.agents.policy import load_policy

    env = make(load_scenario(scenario), **mission)
    policy = load_policy("planner", env)
    for seed in (1, 2, 3):
        m = run_episode(env, policy, seed)
        assert m["success"], m
        assert 0 < m["uav_distance_lower_bound_km"] <= m["uav_distance_km"], m
        assert 0 < m["uav_energy_lower_bound_wh"] <= m["uav_energy_wh"], m
        assert m["uav_distance_ratio"] == pytest.approx(m["uav_distance_km"] / m["uav_distance_lower_bound_km"])
        assert m["uav_energy_ratio"] == pytest.approx(m["uav_energy_wh"] / m["uav_energy_lower_bound_wh"])
        # the radio's link time and one link at a time: at least 2 x V_min x link_time more than the
        # distance from where the last USV's radio circle begins (what the bound of before counted)
        assert m["uav_distance_lower_bound_km"] > 2 * 12.0 * 200.0 / 1000.0
    env.close()


def test_metrics_without_a_value_are_none_not_nan():
    env = rdv(3600.0)  # the UAV never takes off: nothing read, no ratio to speak of
    env.reset(seed=0)
    while env.agents:
        _, _, _, _, infos = env.step(scripted(0, list(env.agents)))
    m = infos[UAV]["episode_metrics"]

    def floats(x):
        if isinstance(x, dict):
            return [v for y in x.values() for v in floats(y)]
        return [x] if isinstance(x, float) else []

    assert all(math.isfinite(v) for v in floats(m)), m
    assert m["read_times_s"] == dict.fromkeys(USVS) and m["uav_launch_time_s"] is None
    assert m["uav_distance_ratio"] == 0.0 or m["uav_distance_ratio"] is None
    env.close()


# ---- the UAV's flight plan and battery reserve ------------------------------------------------------


def test_hold_launch_is_clamped_to_the_missions_window_and_ends_at_take_off():
    env = rdv(7200.0, launch_time=600.0, launch_hold_max=1200.0)
    env.reset(seed=0)
    assert env.hold_launch(100.0) == 600.0  # not before launch_time
    assert env.hold_launch(5000.0) == 1800.0  # not past launch_time + launch_hold_max
    assert [e[1] for e in env.pop_events()] == ["launch_held"]
    assert env.hold_launch(1500.0) == 1500.0
    while env.uav_state()["phase"] == 0:
        env.step(scripted(0, list(env.agents)))
    events = env.pop_events()
    launched = next(t for t, name, *_ in events if name == "launched")
    assert 1500.0 < launched <= 1502.0  # the launch command at the step reaching 1500 s, the phase at the next
    assert env.hold_launch(6000.0) == 1500.0  # once launched, its launch time stays
    env.close()
    fixed = rdv(3600.0, launch_time=600.0, launch_hold_max=0.0)
    fixed.reset(seed=0)
    assert fixed.hold_launch(5000.0) == 600.0
    fixed.close()


@pytest.mark.parametrize("policy", ["planner", "contour"])
def test_the_battery_reserve_brings_the_uav_home(policy):
    """300 Wh and an early take-off that cannot wait: both controllers would fly to range_out and on until the
    battery is empty; the reserve turns the UAV home with a USV unread, and it lands."""
    from seaair.agents.evaluate import run_episode
    from seaair.agents.policy import load_policy

    sc = load_scenario("rendezvous-paper", {"uav_0.E_bat": 300.0})
    env = make(sc, launch_time=7200.0, launch_hold_max=0.0)
    acting = load_policy(policy, env)
    for seed in (1, 2, 3):
        m = run_episode(env, acting, seed)
        events = [e for e in env.pop_events() if e[1] == "reserve_return"]
        assert m["uav_landed"] and not m["uav_battery_empty"] and m["uav_reserve_return"], m
        assert len(events) == 1 and events[0][3]["unread"], events
        assert 0.0 < m["uav_energy_left_wh"] < 0.15 * 300.0, m  # home with about the reserve's margin left
    env.close()
    off = make(sc, launch_time=7200.0, launch_hold_max=0.0, battery_reserve=False)
    m = run_episode(off, load_policy(policy, off), 1)
    assert m["uav_battery_empty"] and not m["uav_reserve_return"], m
    off.close()


def test_the_battery_reserve_flies_home_at_best_range_speed_whatever_the_action():
    env = make(load_scenario("rendezvous-paper", {"uav_0.E_bat": 150.0}), launch_time=0.0, launch_hold_max=0.0)
    env.reset(seed=0)
    fast = {a: np.array([1.0], np.float32) if a == UAV else np.array([0.0, 0.0], np.float32) for a in env.agents}
    Vs, fired = [], None
    while env.agents:
        _, _, _, _, infos = env.step({a: fast[a] for a in env.agents})
        if fired is None and any(e[1] == "reserve_return" for e in env.pop_events()):
            fired = env.master.time
        if fired is not None and infos[UAV]["state"]["phase"] == 3:
            Vs.append(infos[UAV]["state"]["V"])
    m = infos[UAV]["episode_metrics"]
    assert fired is not None and m["uav_landed"] and not m["uav_battery_empty"], m
    assert Vs and Vs[-1] == pytest.approx(20.0, abs=0.05)  # not the 28 m/s its action asks for
    env.close()


def test_the_mission_observation_adds_the_plan_each_episode_of_a_family_draws():
    # observation "mission": "full" and then, for every agent, what a family varies and the plan tells before
    # the mission (hours to launch, battery, radio range, BeiDou period), so one policy can act on all of them
    full = make("rendezvous-paper-random")
    env = make("rendezvous-paper-random", observation="mission")
    extra = 1 + len(rendezvous.PLAN_SCALES)
    for a in env.possible_agents:
        assert env.observation_space(a).shape[0] == full.observation_space(a).shape[0] + extra
    seen = set()
    for seed in (3, 4):
        obs, _ = env.reset(seed=seed)
        ref, _ = full.reset(seed=seed)
        s, scales = env.settings, rendezvous.PLAN_SCALES
        want = np.array([(s.launch_time - env.master.time) / env.scenario.duration, env.E_bat / scales["battery_wh"],
                         s.d_max / scales["d_max_m"], s.beidou_period / scales["beidou_period_s"]], np.float32)
        for a in env.possible_agents:
            np.testing.assert_array_equal(obs[a][:-extra], ref[a])
            np.testing.assert_array_equal(obs[a][-extra:], want)
        seen.add(tuple(want.tolist()))
        assert env.observation_space(UAV).contains(obs[UAV])
    assert len(seen) == 2  # two seeds, two plans
