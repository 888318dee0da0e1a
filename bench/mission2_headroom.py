"""How much UAV energy any mission-2 controller could save over the schedule planner (issue 16, item 3): a
lower bound that holds for every controller, beside the planner, on the same held-out seeds.

The link-aware bound in every episode's metrics (orchestrator/envs/bounds.py) is computed from the USVs' tracks
as the controller moved them; another controller would have moved them elsewhere. Here each USV may be
anywhere within `width` metres of its target isotherm (the Eddy FMU's noise-free field at every decision time,
contoured on a grid along the UAV's course), at any speed: `band_reach` of that bounds the flight of every
controller whose USVs keep to their isotherms within `width` - the planner, MADDPG over speeds, any heading
controller - so its mean is the least UAV energy any of them could spend on these seeds. The issue's target,
UAV energy <= 0.95x the planner's, can be met only where that mean is below 0.95x the planner's mean energy.

The margin for the isotherms' motion between two decision times is measured, not assumed: the largest
distance a contour vertex near the course moved from one decision time to the next (both ways) is added to
the radius. Checks: the band bound is never above the planner's own track bound where its USVs kept within
`width` (a count of seeds where it is: those USVs strayed further), and the grid FMU gives the run FMU's
temperatures.

    .venv/bin/python bench/mission2_headroom.py [--episodes 100] [--family NAME ...] [--width 250 --width 500 ...]
                                                [--out FILE]
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import contourpy  # noqa: E402
import numpy as np  # noqa: E402
from publish import invocation, machine, publish  # noqa: E402
from tqdm import tqdm  # noqa: E402

from seaair.agents.evaluate import json_safe, run_episode  # noqa: E402
from seaair.orchestrator.envs.bounds import Course, band_reach  # noqa: E402
from seaair.orchestrator.families import HELDOUT_SEED_MIN  # noqa: E402
from seaair.orchestrator.fmu import describe  # noqa: E402
from seaair.orchestrator.scenario import load_scenario  # noqa: E402
from seaair.reports.eddy_field import EddyField  # noqa: E402
from seaair.runs import build  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "mission2_headroom.json"
FAMILIES = ("rendezvous-paper-random", "rendezvous-eddy-random")
WIDTHS = (250.0, 500.0, 1000.0)
GRID_M = 200.0  # the field's grid along and across the course
STRIP_M = 8000.0  # its half-width: the families' largest radio range (5 km), the widest band and a margin


def eddy_parameters(env: Any) -> dict[str, Any]:
    """The episode's eddy parameters as its FMU got them: the scenario's, with what the family drew for it."""
    spec = env.scenario.component(env.eddy)
    drawn = {k.split(".", 1)[1]: v for k, v in env.episode_parameters.items() if k.startswith(f"{env.eddy}.")}
    return {**spec.parameters, **drawn}


class CourseStrip:
    """The eddy's noise-free field on a grid along the UAV's course, at the decision times, by its FMU (the
    128-probe build of our Eddy model where the run has the 8-probe one: the same equations, 16x fewer calls)."""

    def __init__(self, env: Any, parameters: dict[str, Any], course: Course, half_width: float):
        spec = env.scenario.component(env.eddy)
        path = spec.path.with_name("Eddy128.fmu") if spec.path.name == "Eddy.fmu" else spec.path
        self.field = EddyField(describe(path), env.eddy, parameters, step_size=env.scenario.step_size,
                               decimation=spec.decimation)
        if path != spec.path:
            self._check(EddyField(describe(spec.path), env.eddy, parameters, step_size=env.scenario.step_size,
                                  decimation=spec.decimation), course)
        self.course = course
        s = np.arange(0.0, course.range_out + GRID_M, GRID_M)
        c = np.arange(-half_width, half_width + GRID_M, GRID_M)
        period = float(env.settings.control_period)
        self.times = np.arange(0.0, float(env.scenario.duration) + period, period)
        S, C = np.meshgrid(s, c)
        h = course.heading
        self.x = course.origin[0] + S * math.cos(h) - C * math.sin(h)
        self.y = course.origin[1] + S * math.sin(h) + C * math.cos(h)
        self._contours: dict[int, Any] = {}  # decision index -> contour generator of that time's field

    def _check(self, run_field: EddyField, course: Course) -> None:
        s = np.linspace(0.0, course.range_out, 16)
        x, y = course.origin[0] + s * math.cos(course.heading), course.origin[1] + s * math.sin(course.heading)
        for t in (0.0, 3600.0):
            if not np.array_equal(self.field.temperature(x, y, t), run_field.temperature(x, y, t)):
                raise SystemExit(f"the grid FMU {self.field.info.path.name} does not give the run FMU's field")
        run_field.close()

    def _contour(self, k: int) -> Any:
        if k not in self._contours:
            temps = self.field.temperature(self.x, self.y, float(self.times[k]))
            self._contours[k] = contourpy.contour_generator(self.x, self.y, temps)
        return self._contours[k]

    def isotherm(self, target: float) -> list[list[np.ndarray]]:
        """The isotherm T = target at every decision time: polylines of (x, y) rows [m]."""
        return [[np.asarray(line) for line in self._contour(k).lines(target) if len(line)]
                for k in range(self.times.size)]


def motion(curves: list[list[np.ndarray]], course: Course, radius: float) -> float:
    """The largest distance [m] a vertex within `radius` of the course moved from one decision time to the next,
    to the nearest vertex of the other curve (both ways; a curve that leaves the strip counts as infinite)."""
    def near(lines: list[np.ndarray]) -> np.ndarray:
        pts = np.concatenate(lines) if lines else np.empty((0, 2))
        return pts[np.abs(course.frame(pts[:, 0], pts[:, 1])[1]) <= radius]

    worst = 0.0
    for a, b in zip(curves, curves[1:]):
        pa, pb = near(a), near(b)
        every_a = np.concatenate(a) if a else np.empty((0, 2))
        every_b = np.concatenate(b) if b else np.empty((0, 2))
        for p, q in ((pa, every_b), (pb, every_a)):
            if not len(p):
                continue
            if not len(q):
                return math.inf
            d = np.sqrt(((p[:, None, :] - q[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
            worst = max(worst, float(d.max()))
    return worst


def episode(env: Any, policy: Any, seed: int, widths: tuple[float, ...], strips: dict, half_width: float
            ) -> dict[str, Any]:
    m = run_episode(env, policy, seed)
    course = env.flight_course
    parameters = eddy_parameters(env)
    key = (tuple(sorted(parameters.items())), course, half_width)
    if key not in strips:  # one field per eddy and course: a family that draws neither shares it across draws
        strips[key] = CourseStrip(env, parameters, course, half_width)
    strip = strips[key]
    d_max = float(env.settings.d_max)
    curves = {u: strip.isotherm(float(v.T_target)) for u, v in env.vehicles.items()}
    moved = max(motion(c, course, d_max + max(widths) + GRID_M) for c in curves.values())
    if d_max + max(widths) + moved + GRID_M > half_width:
        raise SystemExit(f"seed {seed}: the radio range {d_max:g} m, the widest band {max(widths):g} m and the "
                         f"isotherms' motion {moved:.0f} m do not fit the strip's {half_width:g} m: raise --strip")
    row: dict[str, Any] = {"seed": seed, "success": bool(m.get("success")), "energy_wh": m["uav_energy_wh"],
                           "track_bound_wh": m["uav_energy_lower_bound_wh"], "d_max_m": d_max, "band": {}}
    for w in widths:
        reaches = {u: band_reach(strip.times, c, course, d_max + w + moved) for u, c in curves.items()}
        b = env.flight_bounds(reaches)
        row["band"][str(int(w))] = {"bound_wh": b.energy_wh, "isotherm_motion_m": moved}
    return row


def summarize(rows: list[dict[str, Any]], widths: tuple[float, ...]) -> dict[str, Any]:
    energy = [r["energy_wh"] for r in rows]
    track = [r["track_bound_wh"] for r in rows if r["track_bound_wh"] is not None]
    out: dict[str, Any] = {"episodes": len(rows), "planner_success_rate": sum(r["success"] for r in rows) / len(rows),
                           "planner_energy_wh_mean": statistics.fmean(energy),
                           "track_bound_wh_mean": statistics.fmean(track) if track else None, "widths": {}}
    for w in widths:
        key = str(int(w))
        bound = [r["band"][key]["bound_wh"] for r in rows]
        ok = [(r, b) for r, b in zip(rows, bound) if b is not None]
        mean_b = statistics.fmean(b for _, b in ok) if ok else None
        mean_e = statistics.fmean(r["energy_wh"] for r, _ in ok) if ok else None
        per = sorted(b / r["energy_wh"] for r, b in ok)
        out["widths"][key] = {
            "band_bound_wh_mean": mean_b,
            "band_bound_over_planner": mean_b / mean_e if ok else None,
            "band_bound_over_track_bound":
                mean_b / statistics.fmean(r["track_bound_wh"] for r, _ in ok) if ok else None,
            "per_seed_band_bound_over_planner": {"min": per[0], "median": per[len(per) // 2], "max": per[-1]}
            if per else None,
            "target_0_95_planner_feasible": bool(ok) and mean_b <= 0.95 * mean_e,
            "seeds_where_0_95_planner_is_above_the_bound": sum(p <= 0.95 for p in per) / len(rows),
            "seeds_band_bound_above_track_bound": sum(
                1 for r, b in ok if r["track_bound_wh"] is not None and b > r["track_bound_wh"] + 1e-9),
            "seeds_without_bound": len(rows) - len(ok),
            "isotherm_motion_m_max": max(r["band"][key]["isotherm_motion_m"] for r in rows),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=100, help="held-out seeds per family (default 100)")
    ap.add_argument("--family", action="append", default=None, metavar="SCENARIO",
                    help="a mission-2 scenario or family (repeatable; default: " + ", ".join(FAMILIES) + ")")
    ap.add_argument("--width", action="append", type=float, default=None, metavar="M",
                    help="how far [m] a USV may be from its isotherm (repeatable; default: "
                         + ", ".join(f"{w:g}" for w in WIDTHS) + ")")
    ap.add_argument("--strip", type=float, default=STRIP_M, metavar="M",
                    help=f"half-width [m] of the field's grid either side of the course (default {STRIP_M:g}): "
                         "at least the radio range plus the widest --width plus the isotherms' motion")
    ap.add_argument("--out", type=Path, default=RESULT, help="where to write the JSON")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args()
    families = args.family or list(FAMILIES)
    widths = tuple(args.width or WIDTHS)
    seeds = list(range(HELDOUT_SEED_MIN, HELDOUT_SEED_MIN + args.episodes))
    t0 = time.perf_counter()
    bar = tqdm(total=len(families) * len(seeds), disable=args.quiet, unit="episode", file=sys.stderr,
               dynamic_ncols=True)
    out: dict[str, Any] = {}
    for name in families:
        bar.set_description(name)
        try:  # a scenario that is not a one-UAV rendezvous has no such bound: say so, not a traceback
            env, policy = build(load_scenario(name), "planner")
        except ValueError as exc:
            raise SystemExit(f"mission2_headroom: {name}: {exc}") from None
        if not hasattr(env, "flight_bounds"):
            env.close()
            raise SystemExit(f"mission2_headroom: {name}: a fleet scenario; the bound is of one UAV's round trip")
        strips: dict = {}
        rows = []
        try:
            for seed in seeds:
                rows.append(episode(env, policy, seed, widths, strips, args.strip))
                bar.update()
        finally:
            env.close()
            for s in strips.values():
                s.field.close()
        out[name] = {"summary": summarize(rows, widths), "episodes": rows}
    bar.close()
    publish(json_safe({"benchmark": "mission2_headroom", "command": invocation(), "machine": machine(),
                       "seeds": [seeds[0], seeds[-1]], "grid_m": GRID_M, "families": out,
                       "elapsed_s": round(time.perf_counter() - t0, 1)}), args.out)


if __name__ == "__main__":
    sys.exit(main())
