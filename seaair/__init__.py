"""seaair: an FMU co-simulation digital twin for sea-air cooperative observation of ocean eddies.

The Python façade, for notebooks and scripts (the `seaair` command does the same from a shell):

    import seaair
    result = seaair.run("isotherm-paper", policy="isotherm-paper-ddpg", trace="out/ip.mcap")
    print(result.status, result.metrics["cross_track_mean_m"])
    seaair.report("out/ip.mcap")                       # -> out/ip.pdf
    env = seaair.make_env("rendezvous-paper", policy="rendezvous-paper-maddpg")   # PettingZoo ParallelEnv
    policy = seaair.load_policy("rendezvous-paper-maddpg", env)
    columns = seaair.simulate(seaair.fmu_path("USV"), stop_time=60, sets={"psi_cmd": 1.0})

The libraries live below: seaair.orchestrator (FMUs, master, SSP, scenarios, roles, traces, envs),
seaair.agents (baselines, DDPG, MADDPG, training) and seaair.reports (PDFs from traces). Importing this
package imports none of them; each name here loads what it needs on first use.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from .orchestrator.runner import RunResult
    from .orchestrator.scenario import Scenario

__all__ = ["fmu_path", "load_policy", "load_scenario", "make_env", "report", "run", "simulate"]


def load_scenario(scenario: str | Path, sets: Mapping[str, Any] | None = None) -> Scenario:
    """A shipped scenario by name (`isotherm-paper`) or a .toml path, with `--set`-style overrides
    (`{"eddy.noise_std": 0.5, "seed": 3, "mission.comms": "ideal"}`)."""
    from .orchestrator.scenario import load_scenario as load

    return load(scenario, sets)


def run(scenario: str | Path | Scenario, policy: str | None = None, *, trace: str | Path | None = None,
        sets: Mapping[str, Any] | None = None, seed: int | None = None, progress: bool = False,
        isolate: bool = False) -> RunResult:
    """One episode of a scenario into an MCAP trace, exactly as `seaair run` does it.

    `policy`: contour, planner, random, a trained policy folder or a shipped name; None runs the FMUs with
    their inputs at start values. `trace` defaults to out/NAME-seedN.mcap. `isolate` runs the FMUs in a
    child process, as the command does, so that one that crashes cannot take this process (a notebook's
    kernel) down. Returns status, metrics, trace."""
    from .runs import run as run_one
    from .runs import scenario_of

    overrides = dict(sets or {})
    if seed is not None:
        overrides["seed"] = seed
    sc = scenario_of(scenario, overrides)
    path = Path(trace) if trace is not None else Path("out") / f"{sc.name}-seed{sc.seed}.mcap"
    return run_one(sc, policy, path, progress=progress, isolate=isolate)


def make_env(scenario: str | Path | Scenario, policy: str | None = None, *, sets: Mapping[str, Any] | None = None,
             **settings: Any) -> Any:
    """The scenario's PettingZoo ParallelEnv. With `policy`, the env as that policy was trained on (its
    observation and reward settings), checked to fit it; `settings` override [mission] keys."""
    from .runs import build, scenario_of

    sc = scenario_of(scenario, sets)
    if policy is None:
        from .orchestrator.envs import make

        return make(sc, **settings)
    env, _ = build(sc, policy, **settings)
    return env


def load_policy(policy: str, env: Any) -> Any:
    """The acting policy (reset(env), act(observations, infos)) for an env made by make_env."""
    from .agents.policy import load_policy as load

    return load(policy, env)


def simulate(source: str | Path, *, stop_time: float | None = None, step_size: float | None = None,
             start_time: float | None = None, sets: Mapping[str, Any] | None = None) -> dict[str, list[float]]:
    """Plain co-simulation of an .fmu or an .ssd/.ssp system: {"time": [...], output: [...]} at every
    communication point, the start included (what `seaair simulate` writes as CSV). Times not given come
    from the default experiment."""
    from .orchestrator.simulate import build_master, output_names
    from .orchestrator.simulate import simulate as run_sim

    master, qualified = build_master(source, step_size=step_size, stop_time=stop_time, start_time=start_time,
                                     sets=dict(sets or {}))
    names, columns = output_names(master, qualified)
    out: dict[str, list[float]] = {"time": [], **{c: [] for c in columns}}

    def row(t: float, values: Any) -> None:
        out["time"].append(float(t))
        for c, x in zip(columns, values):
            out[c].append(float(x))

    try:
        run_sim(master, names, row)
    finally:
        master.close()
    return out


def report(source: str | Path, output: str | Path | None = None, *, figures: str | Path | None = None) -> Path:
    """A PDF report from a run trace, a training trace or a batch folder; returns the PDF's path."""
    from .report_cli import default_output
    from .reports import make_report

    src = Path(source)
    pdf = Path(output) if output is not None else default_output(src)
    make_report(src, pdf, figures_dir=figures)
    return pdf


def fmu_path(model: str) -> Path:
    """The shipped FMU of a model (`Eddy`, `USV`, `UAV`), as the shipped systems use it."""
    from .orchestrator.scenario import SCENARIO_DIR

    path = SCENARIO_DIR / "systems" / "resources" / f"{model}.fmu"
    if not path.is_file():
        known = sorted(p.stem for p in path.parent.glob("*.fmu"))
        raise FileNotFoundError(f"no FMU {model!r} in {path.parent} "
                                f"(there: {', '.join(known) or 'none; build them with make fmus'})")
    return path
