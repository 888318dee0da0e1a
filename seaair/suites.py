"""Held-out evaluation suites: a policy over a fixed list of scenario variants x seeds, each variant beside a
baseline on the same seeds (`seaair eval --suite NAME`, bench/suite.py).

A suite is a TOML file, shipped in scenarios/suites/NAME.toml or given by path:

    description = "..."
    baseline = "contour"                       # the policy every variant is compared with
    policy = "isotherm-paper-ddpg"             # optional: evaluated when --policy is not given
    seeds = { start = 1000000, count = 30 }    # or a list: [1000000, 1000003, ...]; all >= HELDOUT_SEED_MIN

    [[variants]]
    scenario = "isotherm-paper"                # a shipped scenario's name or a path relative to the suite
    name = "isotherm-paper-2x-noise"           # optional (default: the scenario's name); unique in the suite
    set = { "eddy.noise_std" = 1.414 }         # optional: --set overrides of this variant
    policy = "isotherm-eddy-ddpg"              # optional: this variant's policy when --policy is not given

Seeds are held out: they are HELDOUT_SEED_MIN (orchestrator.families) or more, and training refuses to use
any (agents.train.check_training_seeds), so a suite judges a policy on episodes it never trained on. Every
variant runs the policy and the baseline on the same seeds; for a scenario family the same seed draws the
same episode for both.
"""
from __future__ import annotations

import difflib
import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .arguments import MAX_SEED
from .orchestrator.families import HELDOUT_SEED_MIN
from .orchestrator.scenario import SCENARIO_DIR, Scenario, load_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SUITE_DIR = SCENARIO_DIR / "suites"
SUITE_KEYS = ("description", "baseline", "policy", "seeds", "variants")
VARIANT_KEYS = ("scenario", "name", "set", "policy")
MAX_SUITE_SEEDS = 10_000
# per mission: the per-episode metrics whose spread (standard deviation, worst episode) a table shows, and
# which way is worse
SPREAD = {"isotherm": {"cross_track_mean_m": max, "cross_track_max_m": max},
          "rendezvous": {"uav_energy_wh": max, "uav_distance_km": max, "usvs_read": min,
                         "usv_cross_track_mean_m": max},
          "fleet": {"uav_energy_wh": max, "fraction_read": min, "time_to_read_all_s": max}}

__all__ = ["HELDOUT_SEED_MIN", "Suite", "SuiteError", "Variant", "find_suite", "format_suite", "load_suite",
           "run_suite", "suite_names"]


class SuiteError(ValueError):
    """A suite file that cannot be run; the message names the file, the key and what was expected."""


@dataclass(frozen=True)
class Variant:
    name: str
    scenario: str                       # a shipped name or an absolute path
    sets: dict[str, Any] = field(default_factory=dict)
    policy: str | None = None


@dataclass(frozen=True)
class Suite:
    name: str
    path: Path
    description: str
    baseline: str
    seeds: list[int]
    variants: list[Variant]
    policy: str | None = None


def suite_names() -> list[str]:
    return sorted(p.stem for p in SUITE_DIR.glob("*.toml"))


def find_suite(name_or_path: str | Path) -> Path:
    """A suite by path, or by name among the shipped ones (scenarios/suites/NAME.toml)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.is_file():
        return p.resolve()
    shipped = SUITE_DIR / f"{name_or_path}.toml"
    if shipped.is_file():
        return shipped
    raise SuiteError(f"no suite {str(name_or_path)!r}: not a .toml file, and not a shipped suite "
                     f"({', '.join(suite_names()) or 'none'})")


def _err(path: Path, key: str, expected: str, got: Any) -> SuiteError:
    return SuiteError(f"{path}: key '{key}': expected {expected}, got {got!r}")


def _unknown(path: Path, prefix: str, key: str, allowed: tuple[str, ...]) -> SuiteError:
    close = difflib.get_close_matches(key, allowed, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else f"; allowed keys: {', '.join(allowed)}"
    return SuiteError(f"{path}: unknown key '{prefix}{key}'{hint}")


def _seeds(path: Path, value: Any) -> list[int]:
    def whole(x: Any) -> bool:
        return isinstance(x, int) and not isinstance(x, bool)

    if isinstance(value, dict):
        for k in value:
            if k not in ("start", "count"):
                raise _unknown(path, "seeds.", k, ("start", "count"))
        start, count = value.get("start"), value.get("count")
        if not whole(start):
            raise _err(path, "seeds.start", "the first seed, a whole number", start)
        if not (whole(count) and 1 <= count <= MAX_SUITE_SEEDS):
            raise _err(path, "seeds.count", f"how many seeds, 1 to {MAX_SUITE_SEEDS}", count)
        seeds = list(range(start, start + count))
    elif isinstance(value, list) and value and all(whole(x) for x in value):
        seeds = list(value)
        if len(set(seeds)) != len(seeds) or len(seeds) > MAX_SUITE_SEEDS:
            raise _err(path, "seeds", f"at most {MAX_SUITE_SEEDS} different seeds", value)
    else:
        raise _err(path, "seeds", "a list of seeds or { start = FIRST, count = N }", value)
    low = [s for s in seeds if s < HELDOUT_SEED_MIN or s > MAX_SEED]
    if low:
        raise _err(path, "seeds", f"held-out seeds, {HELDOUT_SEED_MIN} to {MAX_SEED} (training uses the seeds below "
                   f"{HELDOUT_SEED_MIN}), not {low[0]}", value)
    return seeds


def _policy_name(path: Path, key: str, value: Any) -> str | None:
    if value is not None and not (isinstance(value, str) and value):
        raise _err(path, key, "a policy: contour, planner, random, a shipped name or a folder", value)
    return value


def load_suite(name_or_path: str | Path) -> Suite:
    """Read and check a suite (scenarios are loaded when the suite runs)."""
    path = find_suite(name_or_path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise SuiteError(f"{path}: not valid TOML: {exc}") from None
    for k in raw:
        if k not in SUITE_KEYS:
            raise _unknown(path, "", k, SUITE_KEYS)
    baseline = _policy_name(path, "baseline", raw.get("baseline"))
    if baseline is None:
        raise SuiteError(f"{path}: missing key 'baseline': expected the policy every variant is compared with, "
                         "e.g. contour (mission 1) or planner (mission 2)")
    if "seeds" not in raw:
        raise SuiteError(f"{path}: missing key 'seeds': expected a list of held-out seeds (>= {HELDOUT_SEED_MIN}) or "
                         f"{{ start = {HELDOUT_SEED_MIN}, count = N }}")
    seeds = _seeds(path, raw["seeds"])
    tables = raw.get("variants")
    if not (isinstance(tables, list) and tables and all(isinstance(t, dict) for t in tables)):
        raise _err(path, "variants", "one or more [[variants]] tables", tables)
    variants, names = [], set()
    for i, t in enumerate(tables):
        prefix = f"variants[{i}]."
        for k in t:
            if k not in VARIANT_KEYS:
                raise _unknown(path, prefix, k, VARIANT_KEYS)
        scenario = t.get("scenario")
        if not (isinstance(scenario, str) and scenario):
            raise _err(path, prefix + "scenario", "a shipped scenario's name or a scenario file", scenario)
        rel = path.parent / scenario
        scenario = str(rel.resolve()) if rel.is_file() else scenario
        sets = t.get("set", {})
        if not isinstance(sets, dict):
            raise _err(path, prefix + "set", 'a table of --set NAME = VALUE, e.g. { "eddy.noise_std" = 1.4 }', sets)
        name = t.get("name", Path(scenario).stem if scenario.endswith(".toml") else scenario)
        if not (isinstance(name, str) and name) or name in names:
            raise _err(path, prefix + "name", "a name no other variant of the suite has", name)
        names.add(name)
        variants.append(Variant(name, scenario, dict(sets), _policy_name(path, prefix + "policy", t.get("policy"))))
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise _err(path, "description", "a string", description)
    return Suite(path.stem, path, description, baseline, seeds, variants,
                 _policy_name(path, "policy", raw.get("policy")))


def run_suite(suite: Suite, policy: str | None = None, *, episodes: int | None = None,
              sets: Mapping[str, Any] | None = None, progress: bool = False) -> dict[str, Any]:
    """Evaluate `policy` (else each variant's or the suite's) and the suite's baseline on every variant and the
    suite's seeds (the first `episodes` of them), `sets` overriding every variant's scenario. Returns plain
    JSON-able data: per variant, both aggregates (agents.evaluate), spreads and every episode's metrics;
    a metric without a value is None."""
    from tqdm import tqdm

    from .agents.evaluate import json_safe

    seeds = suite.seeds[:episodes] if episodes else list(suite.seeds)
    jobs = []
    for v in suite.variants:
        chosen = policy or v.policy or suite.policy
        if chosen is None:
            raise SuiteError(f"{suite.path}: variant {v.name!r} names no policy and the suite none: give --policy")
        jobs.append((v, chosen))
    # every scenario loads (and is checked) before the first episode runs
    scenarios = {v.name: load_scenario(v.scenario, {**v.sets, **(sets or {})}) for v in suite.variants}
    bar = tqdm(total=2 * len(jobs) * len(seeds), disable=not progress, unit="episode", desc=f"suite {suite.name}",
               file=sys.stderr, dynamic_ncols=True)
    out: dict[str, Any] = {"suite": suite.name, "path": str(suite.path), "description": suite.description,
                           "baseline": suite.baseline, "seeds": seeds, "variants": []}
    try:
        for v, chosen in jobs:
            scenario = scenarios[v.name]
            row: dict[str, Any] = {"name": v.name, "scenario": scenario.name, "sets": v.sets,
                                   "mission": scenario.mission.get("kind"), "family": sorted(scenario.family)}
            for role, spec in (("policy", chosen), ("baseline", suite.baseline)):
                bar.set_postfix_str(f"{v.name}: {spec}")
                row[role] = evaluate_variant(scenario, spec, seeds, on_episode=lambda *_: bar.update())
            out["variants"].append(row)
    finally:
        bar.close()
    return json_safe(out)


def evaluate_variant(scenario: Scenario, spec: str, seeds: list[int],
                     on_episode: Callable[..., Any] | None = None) -> dict[str, Any]:
    """One policy on one loaded variant and its seeds, as a suite's result records it: the aggregate
    (agents.evaluate), the headline metrics' spread and every episode's metrics."""
    from .agents.evaluate import evaluate_seeds
    from .runs import build

    env, acting = build(scenario, spec)
    try:
        summary, runs = evaluate_seeds(env, acting, seeds, on_episode=on_episode)
    finally:
        env.close()
    return {"name": spec, "metrics": summary, "spread": _spread(runs, scenario.mission.get("kind")), "episodes": runs}


def _spread(runs: list[dict[str, Any]], mission: str | None) -> dict[str, Any]:
    """Standard deviation and worst episode of the headline metrics, over the episodes that have a value."""
    out = {}
    for key, worst in SPREAD.get(mission or "", {}).items():
        vals = [r.get(key) for r in runs]
        vals = [float(x) for x in vals if isinstance(x, (int, float)) and math.isfinite(x)]
        out[key] = {"std": float(_std(vals)) if vals else None, "worst": worst(vals) if vals else None,
                    "missing": len(runs) - len(vals)}
    return out


def _std(vals: list[float]) -> float:
    mean = sum(vals) / len(vals)
    return math.sqrt(sum((x - mean) ** 2 for x in vals) / len(vals))


def format_suite(result: Mapping[str, Any]) -> str:
    """One table per variant: each metric of the policy beside the baseline's on the same seeds."""
    seeds = result["seeds"]
    consecutive = len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1))
    span = f"{seeds[0]}..{seeds[-1]}" if consecutive else ", ".join(map(str, seeds))
    lines = [f"suite {result['suite']}: {len(result['variants'])} variants x {len(seeds)} seeds ({span}), "
             f"baseline {result['baseline']}"]
    if result.get("description"):
        lines.append(result["description"])
    for v in result["variants"]:
        pol, base = v["policy"], v["baseline"]
        family = f", a family drawing {', '.join(v['family'])}" if v["family"] else ""
        lines += ["", f"{v['name']} ({v['scenario']}{family})"]
        rows = [("metric", pol["name"], base["name"])]
        for key in pol["metrics"]:
            rows.append((key, _text(pol["metrics"][key]), _text(base["metrics"].get(key))))
        for key, s in pol["spread"].items():
            b = base["spread"].get(key, {})
            worst = "highest" if SPREAD.get(v["mission"], {}).get(key) is max else "lowest"
            rows.append((f"{key} std", _text(s["std"]), _text(b.get("std"))))
            rows.append((f"{key} {worst}", _text(s["worst"]), _text(b.get("worst"))))
        widths = [max(len(r[i]) for r in rows) for i in range(3)]
        for i, r in enumerate(rows):
            cells = [c.ljust(w) if j == 0 else c.rjust(w) for j, (c, w) in enumerate(zip(r, widths))]
            lines.append("  " + "  ".join(cells))
            if i == 0:
                lines.append("  " + "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _text(x: Any) -> str:
    return "n/a" if x is None else f"{x:.4g}" if isinstance(x, float) else str(x)
