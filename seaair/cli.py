"""seaair: a co-simulation digital twin for sea-air cooperative observation of ocean eddies.

Run FMUs and SSP systems, run mission scenarios into MCAP traces, and check partner FMUs against the
role contracts. `seaair COMMAND --help` explains each command."""
from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .arguments import POLICY_HELP, scenario_overrides, swap_options

DEFAULT_OUT = Path("out")


def _sets(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", dest="sets", action="append", metavar="NAME=VALUE", default=[],
                   help="override a parameter, e.g. --set eddy.noise_std=0.5 (repeatable); values are "
                        "read as TOML: 1.5, 3, true, \"start\"")


def cmd_simulate(args: argparse.Namespace) -> int:
    from .orchestrator.scenario import parse_sets
    from .orchestrator.simulate import (
        InputTable,
        build_master,
        column_kinds,
        output_names,
        simulate,
        simulate_to_trace,
        write_csv,
    )

    sets = parse_sets(args.sets)
    master, qualified = build_master(args.source, step_size=args.step_size, stop_time=args.stop_time,
                                     start_time=args.start_time, sets=sets)
    names, columns = output_names(master, qualified)
    inputs = InputTable(args.input, master, qualified) if args.input else None
    out = Path(args.output) if args.output else Path(f"{Path(args.source).stem}.csv")
    error = None
    try:
        if out.suffix == ".mcap":
            error = simulate_to_trace(master, args.source, out, sets, inputs)
        else:
            row, close = write_csv(out, columns, column_kinds(master, names))
            try:
                simulate(master, names, row, inputs)
            finally:
                close()
    finally:
        master.close()
    if error:
        print(f"seaair: error: {error}; the trace {out} holds the steps before it", file=sys.stderr)
        return 1
    stop = master.terminated
    end = f"t = {stop.time:g} s, where {stop.message()}" if stop else f"t = {master.stop_time:g} s"
    print(f"wrote {out} ({len(columns)} outputs, step {master.step_size:g} s, to {end})")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from .orchestrator.scenario import load_scenario
    from .runs import run

    sets = scenario_overrides(args)
    if args.seed is not None:
        sets["seed"] = args.seed
    scenario = load_scenario(args.scenario, sets)
    trace = Path(args.trace) if args.trace else DEFAULT_OUT / f"{scenario.name}-seed{scenario.seed}.mcap"
    result = run(scenario, args.policy, trace, progress=not args.quiet, isolate=not args.in_process)
    if result.error:
        print(f"seaair: error: {result.error}; the trace {result.trace} is finished and holds the run up to "
              f"t = {result.sim_time:g} s", file=sys.stderr)
        return 1
    if args.policy is None:
        print(f"{result.status}: {scenario.name}, seed {scenario.seed}, {result.steps} steps to "
              f"t = {result.sim_time:g} s with inputs at their start values (no --policy); trace {result.trace}")
    else:
        print(f"{result.status}: {scenario.name}, seed {scenario.seed}, policy {args.policy}, "
              f"t = {result.sim_time:g} s; trace {result.trace}")
        print(format_metrics(result.metrics))
    return 0


def format_metrics(metrics: dict) -> str:
    """One line a metric; a metric without a value (None: a USV never read, an isotherm never acquired) is n/a."""
    def text(x: Any) -> str:
        return "n/a" if x is None else f"{x:.4g}" if isinstance(x, float) else str(x)

    lines = []
    for k, v in metrics.items():
        if isinstance(v, dict):
            lines.append(f"  {k:24s} " + ", ".join(f"{a}: {text(x)}" for a, x in v.items()))
        else:
            lines.append(f"  {k:24s} {text(v)}")
    return "\n".join(lines)


def cmd_train(args: argparse.Namespace) -> int:
    import shlex
    import time

    from .agents.train import train, training_config
    from .orchestrator.envs import make
    from .orchestrator.scenario import load_scenario, parse_sets

    sets = parse_sets(args.sets)
    scenario = load_scenario(args.scenario, sets)
    out = Path(args.out)
    if args.algo == "ddpg":
        from .agents.ddpg import DDPGLearner as Learner
        from .agents.ddpg import preset
    elif args.algo == "shared":
        from .agents.shared import SharedLearner as Learner
        from .agents.shared import preset
    else:
        from .agents.maddpg import MADDPGLearner as Learner
        from .agents.maddpg import preset
    changes = {"seed": args.seed}
    if args.episodes is not None:
        changes["episodes"] = args.episodes
    if args.heading is not None:
        if args.algo not in ("maddpg", "shared"):
            raise ValueError("--heading sets mission 2's heading controller: use it with --algo maddpg or shared")
        changes["heading"] = args.heading
    if args.eval_episodes is not None:
        changes["eval_episodes"] = args.eval_episodes
    if args.eval_every is not None:
        changes["eval_every"] = args.eval_every
    if args.focal is not None:
        if args.algo != "shared":
            raise ValueError("--focal sets the shared learner's trained agents per transition: use --algo shared")
        changes["focal"] = args.focal
    config = training_config(preset, args.preset, sets, **changes)

    def make_env():
        return make(scenario, **config.env)

    probe = make_env()
    learner = Learner(probe, config)
    probe.close()
    meta = {"algo": args.algo, "preset": args.preset, "scenario": scenario.name, "scenario_path": str(scenario.path),
            "sets": sets, "seed": args.seed, "hyperparameters": config.to_json(), **learner.describe(),
            "command": "seaair " + shlex.join(args.argv)}
    t0 = time.monotonic()
    result = train(make_env, learner, episodes=config.episodes, out=out, seed=args.seed, eval_every=config.eval_every,
                   eval_episodes=config.eval_episodes, config=meta, resume=args.resume, progress=not args.quiet,
                   select_best=args.select_best)
    chosen = (f"the best evaluation's, after {result.kept_episode} episodes"
              if result.kept_episode is not None else "the last evaluation's")
    print(f"trained {args.algo} ({args.preset}) on {scenario.name} for {config.episodes} episodes in "
          f"{time.monotonic() - t0:.0f} s; policy ({chosen}) in {out}/policy.pt, training trace in {out}/")
    print(format_metrics(result.final_eval))
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    import json

    from .agents.evaluate import evaluate, json_safe
    from .orchestrator.scenario import load_scenario
    from .runs import build

    if args.suite is not None:
        return _eval_suite(args)
    if args.scenario is None:
        raise ValueError("seaair eval: give a SCENARIO, or --suite NAME")
    if args.policy is None:
        raise ValueError("seaair eval: --policy is required (with --suite, a suite's variants may name theirs)")
    args.episodes = 5 if args.episodes is None else args.episodes
    args.seed = 10_000 if args.seed is None else args.seed
    scenario = load_scenario(args.scenario, scenario_overrides(args))
    env, policy = build(scenario, args.policy)
    try:
        result = evaluate(env, policy, episodes=args.episodes, seed=args.seed)
    finally:
        env.close()
    if args.json:
        print(json.dumps(json_safe(result), allow_nan=False))
    else:
        print(f"{scenario.name}, policy {args.policy}, {args.episodes} episodes from seed {args.seed}:")
        print(format_metrics(result))
    return 0


def _eval_suite(args: argparse.Namespace) -> int:
    import json

    from .suites import format_suite, load_suite, run_suite

    if args.scenario is not None:
        raise ValueError(f"seaair eval: --suite evaluates the suite's scenarios: give no SCENARIO ({args.scenario!r})")
    if args.seed is not None:
        raise ValueError("seaair eval: --suite evaluates on the suite's held-out seeds: --seed does not apply "
                         "(--episodes N takes the first N of them)")
    suite = load_suite(args.suite)
    result = run_suite(suite, args.policy, episodes=args.episodes, sets=scenario_overrides(args),
                       progress=not args.quiet)
    if args.json:
        print(json.dumps(result, allow_nan=False))
    else:
        print(format_suite(result))
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from .orchestrator.fmu import describe
    from .orchestrator.roles import check_role
    from .orchestrator.units import UNIT_NAMES

    aliases = {}
    for item in args.alias:
        ours, sep, theirs = item.partition("=")
        if not sep:
            raise SystemExit(f"--alias {item!r}: expected OUR_NAME=FMU_NAME, e.g. x=pos_x")
        aliases[ours] = theirs
    info = describe(args.fmu)
    units = {}
    for item in args.unit:  # as a scenario's [components.X] units: the FMU's names
        name, sep, unit = item.partition("=")
        if not sep:
            raise SystemExit(f"--unit {item!r}: expected FMU_NAME=UNIT, e.g. hdg=deg")
        if unit not in UNIT_NAMES:
            raise SystemExit(f"--unit {item!r}: unknown unit {unit!r}; known units: {', '.join(UNIT_NAMES)}")
        if name not in info.variables:
            raise SystemExit(f"--unit {item!r}: {info.path.name} has no variable {name!r} (units go by the FMU's "
                             "names, not ours)")
        units[name] = unit
    report = check_role(info, args.role, aliases, probes=args.probes, units=units)
    print(f"{info.path.name} ({info.model_name}, FMI {info.fmi_version}, {info.generation_tool or 'unknown tool'}) "
          f"as role '{args.role}':\n")
    print(report.table())
    assumed = report.assumption()
    if assumed:
        print(f"\nwarning: {assumed} (the role's units); declare other units with --unit FMU_NAME=UNIT "
              "(in a scenario: [components.NAME] units = {...})", file=sys.stderr)
    absent = [r.requirement.name for r in report.rows if r.requirement.causality == "parameter" and r.absent]
    if absent:
        print(f"\nParameters it has no variable for ({', '.join(absent)}): a mission that reads one takes it from "
              "the scenario, [components.NAME] model = { NAME = VALUE } in the role's unit, and refuses the run "
              "without it.")
    if report.ok:
        print(f"\nOK: {info.path.name} can play '{args.role}'.")
        return 0
    print(f"\nNot usable as '{args.role}': " + "; ".join(report.problems()), file=sys.stderr)
    print("Map differently named variables with --alias OUR_NAME=FMU_NAME (in a scenario: "
          "[components.NAME] aliases = {...}).", file=sys.stderr)
    return 1


def cmd_demo(args: argparse.Namespace) -> int:
    from .agents.checkpoint import pretrained_names
    from .orchestrator.scenario import load_scenario
    from .reports import make_report
    from .runs import run

    scenario = load_scenario(args.scenario, {"duration": args.duration} if args.duration else None)
    policy = args.policy
    if policy is None:
        shipped = f"{scenario.name}-maddpg"
        policy = shipped if shipped in pretrained_names() else "planner"
        if policy == "planner":
            print(f"demo: no pretrained policy {shipped} is shipped; using the classical schedule planner")
    out = Path(args.out)
    trace = out / f"{scenario.name}.mcap"
    mission = scenario.mission
    print(f"demo: {scenario.name}: {len(scenario.components)} FMUs ({', '.join(c.name for c in scenario.components)}),"
          f" {scenario.duration / 3600:g} h simulated, comms {mission.get('comms', 'beidou')}, "
          f"sensor noise {scenario.parameter('eddy', 'noise_std'):g} degC, policy {policy}")
    result = run(scenario, policy, trace, progress=True, isolate=True)
    m = result.metrics
    if result.error:
        print(f"demo: the run failed: {result.error}", file=sys.stderr)
    else:
        nan = float("nan")
        usvs = sum(1 for role in scenario.roles.values() if role == "usv")
        print(f"demo: USVs read {m.get('usvs_read')}/{usvs}, UAV energy used "
              f"{m.get('uav_energy_wh', nan):.0f} Wh, left {m.get('uav_energy_left_wh', nan):.0f} Wh, flown "
              f"{m.get('uav_distance_km', nan):.1f} km, {'landed' if m.get('uav_landed') else 'NOT landed'}")
        if m.get("usv_cross_track_mean_m") is not None:
            print(f"demo: USVs {m['usv_cross_track_mean_m']:.0f} m from their isotherms on average until read "
                  f"(at most {m['usv_cross_track_max_m']:.0f} m)")
    print(f"demo: trace  {trace}")
    pdf = out / f"{scenario.name}.pdf"
    make_report(trace, pdf)
    print(f"demo: report {pdf}")
    return 0 if not result.error else 1


def cmd_schema(args: argparse.Namespace) -> int:
    import json

    from .orchestrator.scenario_schema import json_schema

    text = json.dumps(json_schema(), indent=2, sort_keys=True) + "\n"
    if args.output:
        Path(args.output).write_text(text, encoding="utf-8")
        print(f"wrote {args.output}")
    else:
        sys.stdout.write(text)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from .orchestrator.scenario import load_scenario, parse_sets
    from .orchestrator.ssp_export import export_scenario

    scenario = load_scenario(args.scenario, parse_sets(args.sets))
    out = Path(args.output) if args.output else Path(f"{scenario.name}.ssp")
    done = export_scenario(scenario, out)
    print(f"wrote {out} ({len(done.components)} components, {len(done.resources)} FMUs, parameter set "
          f"{done.parameter_set!r}, step {scenario.step_size:g} s, to t = {scenario.duration:g} s)")
    return 0


def cmd_system(args: argparse.Namespace) -> int:
    from .orchestrator.fleet_system import describe_fleet, write_fleet_system

    done = write_fleet_system(args.output, args.usvs, args.uavs, args.ships, name=args.name, radius=args.radius,
                              centre=args.centre, step_size=args.step_size, stop_time=args.stop_time)
    print(describe_fleet(done))
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .arguments import Parser, count, seconds, seed

    parser = Parser(prog="seaair", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("simulate", help="co-simulate one FMU or an SSP system, no mission",
                       description="Plain co-simulation of an FMU or an SSP system (.ssd/.ssp): inputs at their "
                                   "start values, every output at every communication point, t = 0 included.")
    p.add_argument("source", metavar="FMU_OR_SSD", help="an .fmu, .ssd or .ssp file")
    p.add_argument("--start-time", type=float, default=None, metavar="T0",
                   help="start time [s] (default: the default experiment's, else 0)")
    p.add_argument("--stop-time", type=seconds, default=None, metavar="T",
                   help="end time [s] (default: the FMU's or system's default experiment, else start + 10)")
    p.add_argument("--step-size", type=seconds, default=None, metavar="H",
                   help="communication step [s] (default: the default experiment's; a system without one needs it)")
    p.add_argument("--input", metavar="FILE.csv", default=None,
                   help="input values over time (fmpy's convention: a time column, then one column per input, "
                        "named as the FMU names it or component.variable for a system; reals interpolated, "
                        "integers and booleans held)")
    p.add_argument("-o", "--output", metavar="out.csv|out.mcap",
                   help="CSV (columns: time, then every output) or MCAP trace (default: SOURCE.csv)")
    _sets(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("run", help="run a scenario into an MCAP trace",
                       description="Run a scenario (a shipped name such as isotherm-paper, or a .toml path) "
                                   "from start to end and write its MCAP trace.")
    p.add_argument("scenario", metavar="SCENARIO", help="scenario name or .toml file")
    p.add_argument("--seed", type=seed, default=None, help="seed of this run (default: the scenario's)")
    p.add_argument("--trace", metavar="PATH", help="where to write the trace (default: out/NAME-seedN.mcap)")
    p.add_argument("--policy", metavar="DIR_OR_NAME", default=None,
                   help=f"who acts: {POLICY_HELP}; without it the FMUs run with inputs at their start values")
    p.add_argument("--in-process", action="store_true",
                   help="run the FMUs in this process (for a debugger); by default they run in a child process, so "
                        "that an FMU that crashes it still leaves a finished trace with every step before the crash")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    _sets(p)
    swap_options(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("train", help="train DDPG (mission 1), MADDPG or shared actors (mission 2) on a scenario",
                       description="Train a controller with a progress bar, periodic evaluation, checkpoints "
                                   "(OUT/policy.pt + config.json, loadable with weights_only=True), --resume, and a "
                                   "training trace (OUT/training.mcap: per-episode return, length, losses, Q values).")
    p.add_argument("scenario", metavar="SCENARIO", help="scenario name or .toml file")
    p.add_argument("--algo", choices=("ddpg", "maddpg", "shared"), required=True,
                   help="ddpg for mission 1, maddpg for mission 2; shared for mission 2 at any fleet size (one actor "
                        "per role, mean-field critics: agents/shared.py)")
    p.add_argument("--episodes", type=count(1), default=None, help="training episodes (default: the preset's)")
    p.add_argument("--seed", type=seed, default=0, help="seed of networks, exploration and episodes (default 0)")
    p.add_argument("--preset", choices=("default", "paper", "scratch", "shielded", "residual", "residual-gated",
                                        "residual-approach"),
                   default="default",
                   help="hyper-parameters: paper = the paper's Table 2 / Table 4 with its observation and reward; "
                        "default = our tuned settings (maddpg: residual over the schedule planner's speeds); "
                        "scratch (maddpg) = the tuned settings with MADDPG alone setting the speeds; "
                        "shielded (maddpg) = default inside the read shield (agents/shield.py): the UAV flies the "
                        "planner's speed where the learned one would outrun a read, a USV at its meeting point "
                        "waits at its slowest; "
                        "residual (ddpg) = a learned correction of the contour tracker's heading changes; "
                        "residual-gated (ddpg) = the same, acting only near the isotherm (the tracker approaches); "
                        "residual-approach (ddpg) = the same, acting only on the approach (the tracker tracks)")
    p.add_argument("--heading", default=None, metavar="POLICY",
                   help="maddpg, shared: each USV's heading controller (contour or a DDPG policy such as "
                        "isotherm-eddy-ddpg, whose estimator and heading range the env then takes; default contour; "
                        "shared also takes none: the actor sets the whole action)")
    p.add_argument("--focal", type=count(1), default=None, metavar="K",
                   help="shared: train the critics and actors on K agents of each role per sampled transition "
                        "(random, live ones first; the mean-field pools still see all): on a large fleet an update "
                        "then costs K agents' heads instead of N's (default: all agents)")
    p.add_argument("--eval-episodes", type=count(1), default=None, metavar="N",
                   help="episodes of each periodic evaluation, on the evaluation seeds from 10000 (never a "
                        "training or held-out seed; default: the preset's, 1 for ddpg, 3 for maddpg and shared)")
    p.add_argument("--eval-every", type=count(1), default=None, metavar="N",
                   help="evaluate (and with --select-best, choose) every N training episodes, and after the last "
                        "(default: the preset's, 10 for ddpg, 25 for maddpg and shared)")
    p.add_argument("--select-best", action="store_true",
                   help="keep the policy of the best periodic evaluation instead of the last: mission 1 by mean "
                        "cross-track error, mission 2 by success rate, then UAV energy (config.json's "
                        "'selected' says which episode's). Those seeds, seaair eval's default too, are then the "
                        "policy's validation seeds: judge it on held-out ones (seaair eval --seed 1000000)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--resume", action="store_true", help="continue from OUT/training_state.pt")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    _sets(p)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("eval", help="evaluate a policy on a scenario or a held-out suite (metrics from ground truth)",
                       description="Run a policy for some episodes and print aggregated metrics; --json prints one "
                                   "JSON object (episodes, cross_track_mean_m, ... / success_rate, ...). With --suite "
                                   "NAME (scenarios/suites/NAME.toml, or a suite file): the policy and the suite's "
                                   "baseline on every variant of the suite, on its held-out seeds, one table per "
                                   "variant (--json: one object with every episode).")
    p.add_argument("scenario", metavar="SCENARIO", nargs="?", default=None,
                   help="scenario name or .toml file (not with --suite)")
    p.add_argument("--suite", metavar="NAME", default=None,
                   help="a held-out evaluation suite: a shipped one (mission1-heldout, mission2-heldout, ...) or a "
                        "suite .toml file")
    p.add_argument("--policy", metavar="DIR_OR_NAME", default=None,
                   help=f"{POLICY_HELP} (required, except with a --suite whose variants name their policies)")
    p.add_argument("--episodes", type=count(1), default=None,
                   help="episodes (default 5; with --suite: the first N of the suite's seeds, default all)")
    p.add_argument("--seed", type=seed, default=None,
                   help="seed of the first episode (default 10000; not with --suite)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar (--suite)")
    _sets(p)
    swap_options(p)
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser("check", help="check an FMU against a role contract (eddy, usv, uav)",
                       description="Print what an FMU offers against what the role needs; exits non-zero when "
                                   "something required is missing or wrong.")
    p.add_argument("fmu", metavar="FMU", help="the .fmu file")
    p.add_argument("--role", required=True, choices=("eddy", "usv", "uav"), help="the role it should play")
    p.add_argument("--alias", action="append", default=[], metavar="OUR_NAME=FMU_NAME",
                   help="map one of our variable names to the FMU's (repeatable)")
    p.add_argument("--unit", action="append", default=[], metavar="FMU_NAME=UNIT",
                   help="the unit of an FMU variable that declares none, e.g. hdg=deg (repeatable; as a scenario's "
                        "[components.NAME] units)")
    p.add_argument("--probes", type=count(1), default=1, help="eddy role: how many probes it must serve (default 1)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("demo", help="the demo `make demo` runs: mission 2 with shipped policies, trace and PDF",
                       description="Run rendezvous-eddy (noise, BeiDou messages) with the shipped pretrained "
                                   "policies into out/demo/: an MCAP trace, a PDF report, and a short summary.")
    p.add_argument("--scenario", default="rendezvous-eddy", help="scenario (default rendezvous-eddy)")
    p.add_argument("--policy", default=None, help="policy (default: the shipped SCENARIO-maddpg)")
    p.add_argument("--duration", type=seconds, default=None, help="shorten the simulated time [s]")
    p.add_argument("--out", default=str(DEFAULT_OUT / "demo"), help="output folder (default out/demo)")
    p.set_defaults(func=cmd_demo)

    from .batch_cli import register as register_batch
    p = sub.add_parser("schema", help="print the JSON Schema of scenario files (for editors and CI checks)",
                       description="Print the JSON Schema (draft 2020-12) that scenario TOML files follow, e.g. "
                                   "for an editor's TOML language server (taplo, Even Better TOML) or a CI check.")
    p.add_argument("what", choices=("scenario",), help="which schema: scenario")
    p.add_argument("-o", "--output", metavar="FILE", default=None, help="write it to FILE instead of stdout")
    p.set_defaults(func=cmd_schema)

    p = sub.add_parser("export", help="write a scenario's system as an SSP archive that other SSP tools run",
                       description="Write SCENARIO as an SSP 1.0 archive (.ssp): SystemStructure.ssd with the enabled "
                                   "components, connections and units, the FMUs it uses under resources/, its resolved "
                                   "parameters bound on each component (parameter set named after the scenario), "
                                   "start 0, stop = duration and the step size (OSP annotation) in the "
                                   "DefaultExperiment. E.g. ecos simulate --path NAME.ssp --stepSize H --stopTime T "
                                   "--parameterSet NAME; seaair simulate NAME.ssp --stop-time T.")
    p.add_argument("scenario", metavar="SCENARIO", help="scenario name or .toml file")
    p.add_argument("-o", "--output", metavar="FILE.ssp", default=None, help="the archive (default: NAME.ssp)")
    _sets(p)
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("system", help="write an SSP system of N USVs, M UAVs from K ships and one eddy",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="""\
Write an SSP 1.0 system (.ssd, or a self-contained .ssp archive holding the FMUs) wired as the shipped
rendezvous system, for any fleet size:
  eddy                 Eddy (up to 8 probes) or Eddy128 (up to 128), n_probes = N + M: one probe a vehicle,
                       and a step evaluates only those
  usv_0 .. usv_{N-1}   usv_k.x, .y -> eddy.probe[k+1].x, .y; eddy.probe[k+1].u, .v -> usv_k.u_c, .v_c
  uav_0 .. uav_{M-1}   uav_j.x, .y -> eddy.probe[N+j+1].x, .y
Ships are not components: a mother ship is a UAV's home (its x0, y0, where it returns); UAV j flies from
ship j mod K. Start values, bound on each component in the parameter set NAME: the eddy's centre at
--centre; USV k on the circle of --radius around it at bearing 360 k/N deg, heading clockwise; ship i on
the circle of 2 x radius at bearing 45 + 360 i/K deg, its UAVs heading for the centre (several fanned over
+-45 deg). The eddy's shape keeps the FMU's defaults: a scenario sets it (and may move anything else).

  seaair system --usvs 10 --uavs 2 -o fleet.ssd && seaair simulate fleet.ssd -o fleet.csv
  seaair system --usvs 24 --uavs 3 --ships 1 -o fleet.ssp   (ecos simulate --path fleet.ssp --parameterSet fleet)""")
    p.add_argument("--usvs", type=count(1), required=True, metavar="N",
                   help="USVs, 1 to 128 (with the UAVs, at most 128 vehicles: one eddy probe each)")
    p.add_argument("--uavs", type=count(0), default=0, metavar="M", help="UAVs (default 0)")
    p.add_argument("--ships", type=count(1), default=None, metavar="K",
                   help="mother ships the UAVs fly from, 1 to M (default 1; none without UAVs)")
    p.add_argument("--radius", type=float, default=30_000.0, metavar="R",
                   help="radius [m] of the USVs' start circle; ships at twice it (default 30000)")
    p.add_argument("--centre", type=float, nargs=2, default=(0.0, 0.0), metavar=("X", "Y"),
                   help="the eddy's centre [m] and of the start circles (default 0 0)")
    p.add_argument("--step-size", type=seconds, default=1.0, metavar="H",
                   help="step size [s] of the system's DefaultExperiment (default 1)")
    p.add_argument("--stop-time", type=seconds, default=600.0, metavar="T",
                   help="stop time [s] of the system's DefaultExperiment (default 600)")
    p.add_argument("--name", default=None, help="system and parameter-set name (default: the file's stem)")
    p.add_argument("-o", "--output", metavar="FILE.ssd|FILE.ssp", default="fleet.ssd",
                   help="where to write it (default fleet.ssd); .ssd refers to the built FMUs where they are, "
                        ".ssp holds them")
    p.set_defaults(func=cmd_system)

    from .report_cli import register as register_report

    register_report(sub)
    register_batch(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    func: Callable[[argparse.Namespace], int] = args.func
    import warnings

    # a warning is one line for the user too (the source line Python adds means nothing to them)
    warnings.formatwarning = lambda message, *rest, **kw: f"seaair: warning: {message}\n"
    previous = _sigterm_as_interrupt()
    try:
        return func(args)
    except KeyboardInterrupt:
        print(f"seaair: interrupted ({args.command})", file=sys.stderr)
        return 130
    except Exception as exc:  # never a traceback for the user; --debug shows it
        if args.debug:
            import traceback

            traceback.print_exc()
        message, status = describe_error(exc)
        print(f"seaair: error: {message}", file=sys.stderr)
        return status
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def describe_error(exc: BaseException) -> tuple[str, int]:
    """One line for the user and the exit status: 2 for what the user can fix in their input, 1 otherwise."""
    from .orchestrator.fmu import FmuError
    from .orchestrator.master import MasterError
    from .orchestrator.ssp import SspError
    from .orchestrator.trace import TraceError

    text = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, (ValueError, SspError, FmuError, MasterError, TraceError, FileNotFoundError)):
        return text, 2  # ScenarioError, BatchError, CheckpointError, PolicyMismatch, ReportError are ValueErrors
    if isinstance(exc, OSError):
        where = f" ({exc.filename})" if exc.filename else ""
        return f"{exc.strerror or text}{where}; nothing already written was replaced", 1
    return f"{type(exc).__name__}: {text} (a bug in seaair? run with --debug for the traceback)", 1


def _sigterm_as_interrupt() -> Any:
    """SIGTERM (a scheduler's kill, `timeout`) ends a command the way Ctrl-C does: traces get finished."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt("SIGTERM")

    return signal.signal(signal.SIGTERM, interrupt)


if __name__ == "__main__":
    sys.exit(main())
