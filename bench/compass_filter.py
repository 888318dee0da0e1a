"""How well mission 1's onboard filters average the thermometer (issue 16, item 4): the error of each filter's
temperature estimate, in metres of cross-track, on the same samples.

The contour tracker (on its alpha-beta filter, as shipped) steers each episode; every raw sample and compass
heading a USV's filter receives is recorded, and each candidate filter is then run over the same samples, from
the same first reading. At each decision, after the first five, its temperature estimate is compared with the
true temperature at the vehicle and divided by the true gradient there: the cross-track error a controller
would steer by if it knew the gradient exactly. Candidates: the alpha-beta filter (sensing.TemperatureFilter,
time constant tau) and the compass Kalman filter (sensing.CompassFilter) at several process noises `ekf_q`.
Prints JSON (RMS over every USV and decision, and each episode's RMS as median, min and max; `replay_exact`:
the env's own filter, replayed over the recording, gave its estimates bit for bit) and writes
bench/results/compass_filter.json.

    .venv/bin/python bench/compass_filter.py [--episodes 6] [--out PATH]
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from publish import invocation, machine, publish

from seaair.agents.baselines.contour import ContourTracker
from seaair.orchestrator.envs import make
from seaair.orchestrator.envs.sensing import CompassFilter, TemperatureFilter
from seaair.orchestrator.families import HELDOUT_SEED_MIN
from seaair.orchestrator.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "compass_filter.json"
SCENARIOS = ("isotherm-eddy", "isotherm-eddy-random")
ALPHA_BETA_TAU = (60.0, 120.0)  # s: the tracker's (isotherm-eddy's filter_tau), and twice it
EKF_Q = (0.1, 0.2, 0.3, 0.5)    # the preset default's 0.1 and around it
SKIP = 5                        # decisions before the filters are scored (their start-up)


class Recorder:
    """A USV's filter, recording what it is fed: each decision's samples and headings (a decision may come in
    several blocks; `summary` closes it)."""

    def __init__(self, inner: Any):
        self.inner = inner
        self.decisions: list[tuple[list[float], list[float]]] = []
        self.estimates: list[float] = []  # what the env's own filter gave at each decision
        self._zs: list[float] = []
        self._headings: list[float] = []

    def add_many(self, zs: list[float], headings: list[float] | None = None) -> None:
        self._zs += zs
        self._headings += headings or []
        self.inner.add_many(zs, headings)

    def summary(self):
        self.decisions.append((self._zs, self._headings))
        self._zs, self._headings = [], []
        s = self.inner.summary()
        self.estimates.append(s.filtered)
        return s


def record(scenario: str, seed: int) -> list[dict[str, Any]]:
    """One episode under the tracker: per USV, the reading its filter started from, each decision's samples and
    the env's estimate, the true temperatures and gradients."""
    env = make(load_scenario(scenario))
    tracker = ContourTracker()
    obs, infos = env.reset(seed=seed)
    tracker.reset(env)
    recorders = {u: Recorder(v.filter) for u, v in env.vehicles.items()}
    first = {u: v.filter.level for u, v in env.vehicles.items()}  # the reset's reading, which starts the filter
    for u, v in env.vehicles.items():
        v.filter = recorders[u]
    truth: dict[str, list[tuple[float, float]]] = {u: [] for u in env.vehicles}
    while env.agents:
        obs, _, _, _, infos = env.step(tracker.act(obs, infos))
        probe = env.probe_state()
        for u in infos:
            p = probe[u]
            truth[u].append((p["T_true"], math.hypot(p["dTdx"], p["dTdy"])))
    dt = env.sample_every * env.scenario.step_size
    settings = env.settings
    env.close()
    return [{"first": first[u], "decisions": recorders[u].decisions, "estimates": recorders[u].estimates,
             "truth": truth[u], "dt": dt,
             "filter_tau": settings.filter_tau, "ekf_q_omega": settings.ekf_q_omega, "T_scale": settings.T_scale,
             "horizon": 10.0 * settings.control_period} for u in truth]


def replay(usv: dict[str, Any], f: Any) -> list[Any]:
    """Filter `f`, started from the USV's first reading, over its recorded decisions: each decision's summary."""
    f.reset(usv["first"])
    out = []
    for zs, headings in usv["decisions"]:
        f.add_many(zs, headings)
        out.append(f.summary())
    return out


def replays_exactly(usv: dict[str, Any]) -> bool:
    """The recording is the whole input: the env's own filter, replayed over it, gives its estimates bit for bit."""
    replayed = replay(usv, TemperatureFilter(usv["filter_tau"], usv["dt"]))
    return [s.filtered for s in replayed] == usv["estimates"]


def errors(usv: dict[str, Any], f: Any) -> list[float]:
    """Filter `f` over one USV's recording: its cross-track error [m] at each scored decision."""
    return [(s.filtered - T_true) / grad
            for k, (s, (T_true, grad)) in enumerate(zip(replay(usv, f), usv["truth"], strict=True))
            if k >= SKIP and grad > 0]


def rms(xs: list[float]) -> float:
    return math.sqrt(sum(x * x for x in xs) / len(xs))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=6, help="episodes per scenario, from the held-out seeds")
    p.add_argument("--out", type=Path, default=RESULT)
    args = p.parse_args(argv)
    filters = {f"alpha-beta tau {tau:g} s": (lambda u, tau=tau: TemperatureFilter(tau, u["dt"]))
               for tau in ALPHA_BETA_TAU}
    filters |= {f"compass ekf_q {q:g}": (lambda u, q=q: CompassFilter(u["dt"], u["T_scale"], u["horizon"], q,
                                                                      u["ekf_q_omega"])) for q in EKF_Q}
    started = time.perf_counter()
    seeds = list(range(HELDOUT_SEED_MIN, HELDOUT_SEED_MIN + args.episodes))
    results: dict[str, Any] = {}
    for scenario in SCENARIOS:
        episodes = [record(scenario, seed) for seed in seeds]
        rows = {}
        for name, make_filter in filters.items():
            per_episode = [[e for usv in ep for e in errors(usv, make_filter(usv))] for ep in episodes]
            each = [rms(e) for e in per_episode]
            rows[name] = {"rms_m": rms([e for ep in per_episode for e in ep]), "episode_rms_median_m":
                          statistics.median(each), "episode_rms_min_m": min(each), "episode_rms_max_m": max(each)}
        results[scenario] = {"replay_exact": all(replays_exactly(usv) for ep in episodes for usv in ep),
                             "filters": rows}
    publish({"benchmark": "compass_filter", "command": invocation(), "machine": machine(), "seeds": seeds,
             "steering": "contour tracker on the alpha-beta filter", "scenarios": results,
             "elapsed_s": round(time.perf_counter() - started, 1)}, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
