"""Scenario ergonomics for partners: `extends` (a scenario as a base scenario plus this file's changes),
one-off swaps from the command line (--swap/--alias/--unit, the same as a [components.X] table), aliases
checked on both sides with did-you-mean, and every problem of a swap listed in one refusal."""
from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, SCENARIOS

import seaair
from seaair import cli
from seaair.batch import expand
from seaair.orchestrator.scenario import MAX_EXTENDS, ScenarioError, load_scenario, parse_swaps
from seaair.orchestrator.trace import read_trace

ISOTHERM_SSD = SCENARIOS / "systems" / "isotherm.ssd"
# our usv role's names -> PartnerUSV's: inputs, outputs, and the start parameters rendezvous-paper sets
PARTNER = {"psi_cmd": "heading_setpoint", "U_cmd": "speed_setpoint", "x": "pos_east", "y": "pos_north",
           "psi": "heading", "U": "speed", "x0": "east0", "y0": "north0", "psi0": "heading0"}


def toml_table(table: dict[str, Any]) -> str:
    return "{ " + ", ".join(f"{json.dumps(k)} = {json.dumps(v)}" for k, v in table.items()) + " }"


def write(path: Path, *lines: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def partner_file(tmp: Path, partner: Path, *, aliases: dict[str, str] = PARTNER, extra: tuple[str, ...] = ()) -> Path:
    """rendezvous-paper with usv_1 swapped for PartnerUSV (a copy beside the file, by a relative path), 20 s."""
    shutil.copy(partner, tmp / "PartnerUSV.fmu")
    return write(tmp / "partner-rendezvous.toml", 'extends = "rendezvous-paper"', "duration = 20.0", *extra,
                 "[components.usv_1]", 'source = "PartnerUSV.fmu"', f"aliases = {toml_table(aliases)}")


def refusal(path: Path | str, overrides: dict[str, Any] | None = None) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, overrides)
    return str(info.value)


# ---- extends ------------------------------------------------------------------------------------------


def test_extends_merges_the_base_key_by_key_and_this_file_wins(tmp_path):
    s = load_scenario("rendezvous-paper")
    child = load_scenario(write(tmp_path / "child.toml",
                                'extends = "rendezvous-paper"', "seed = 5",
                                "[parameters]", '"usv_0.x0" = 11000.0',
                                "[mission]", "tolerance_m = 250.0"))
    assert (child.seed, child.step_size, child.duration) == (5, s.step_size, s.duration)
    assert child.system_path == s.system_path  # relative to rendezvous-paper.toml, not to the child
    assert child.component("usv_0").parameters["x0"] == 11000.0  # this file's value
    assert child.component("usv_0").parameters["y0"] == 0.0  # the base's, in the same table
    assert child.component("usv_2").parameters == s.component("usv_2").parameters
    assert child.mission == {**s.mission, "tolerance_m": 250.0}
    assert child.name == "child"  # a name is not inherited: it names the output files
    assert "extends" not in child.raw and child.raw["system"] == str(SCENARIOS / "systems/rendezvous.ssd")


def test_relative_paths_stay_relative_to_the_file_that_wrote_them(tmp_path, partner_usv_fmu):
    # base/base.toml names the system from its folder; a/b/child.toml names the base and the FMU from its own
    system = os.path.relpath(ISOTHERM_SSD, tmp_path / "base")
    base = write(tmp_path / "base" / "base.toml", f"system = {json.dumps(system)}", "step_size = 0.5",
                 "duration = 10.0", "[components.usv_1]", "enabled = false", "[components.usv_2]", "enabled = false")
    (tmp_path / "a" / "fmus").mkdir(parents=True)
    shutil.copy(partner_usv_fmu, tmp_path / "a" / "fmus" / "P.fmu")
    aliases = {k: v for k, v in PARTNER.items() if k not in ("x0", "y0", "psi0")}
    child = write(tmp_path / "a" / "b" / "child.toml", 'extends = "../../base/base.toml"',
                  "[components.usv_0]", 'source = "../fmus/P.fmu"', f"aliases = {toml_table(aliases)}")
    s = load_scenario(child)
    assert s.system_path == ISOTHERM_SSD.resolve()
    assert s.component("usv_0").path == (tmp_path / "a" / "fmus" / "P.fmu").resolve()
    assert [c.name for c in s.components] == ["eddy", "usv_0"]
    assert load_scenario(base).component("usv_0").path.name == "USV.fmu"  # the base alone is unchanged


def test_a_chain_of_extends_merges_every_file_and_errors_name_the_file_with_the_bad_key(tmp_path):
    a = write(tmp_path / "a.toml", 'extends = "isotherm-paper"', "seed = 3", "[parameters]", '"usv_0.x0" = 100.0')
    b = write(tmp_path / "b.toml", 'extends = "a.toml"', "[parameters]", '"usv_0.y0" = 50.0')
    c = write(tmp_path / "c.toml", 'extends = "b.toml"', "duration = 1.0")
    s = load_scenario(c)
    usv = s.component("usv_0").parameters
    assert (s.seed, s.duration, usv["x0"], usv["y0"], usv["psi0"]) == (3, 1.0, 100.0, 50.0, 1.1525719972156676)
    write(a, 'extends = "isotherm-paper"', "sead = 3")  # a typo two files down
    message = refusal(c)
    assert message.startswith(f"{a}: unknown key 'sead' (did you mean 'seed'?)"), message
    write(a, 'extends = "isotherm-paper"', "[parameters]", '"usv_0.speed" = 1.0')
    message = refusal(c)
    assert message.startswith(f"{a}: key 'parameters.usv_0.speed': expected a variable of USV.fmu"), message
    write(b, 'extends = "a.toml"', "[parameters]", '"usv_0.speed" = 2.0')  # b's value wins: b holds the key
    assert refusal(c).startswith(f"{b}: key 'parameters.usv_0.speed'")


def test_a_cycle_of_extends_is_refused_naming_the_chain(tmp_path):
    a = write(tmp_path / "a.toml", 'extends = "b.toml"')
    b = write(tmp_path / "b.toml", 'extends = "a.toml"')
    message = refusal(a)
    assert "cycle" in message and f"{a.resolve()} -> {b.resolve()} -> {a.resolve()}" in message, message
    selfish = write(tmp_path / "self.toml", 'extends = "self.toml"')
    assert f"{selfish.resolve()} -> {selfish.resolve()}" in refusal(selfish)


def test_extends_is_limited_in_depth(tmp_path):
    # s{i} extends s{i + 1}, ..., s{MAX_EXTENDS} extends isotherm-paper: s{i} has MAX_EXTENDS + 1 - i bases
    write(tmp_path / f"s{MAX_EXTENDS}.toml", 'extends = "isotherm-paper"')
    for i in range(MAX_EXTENDS - 1, -1, -1):
        write(tmp_path / f"s{i}.toml", f'extends = "s{i + 1}.toml"')
    assert f"more than {MAX_EXTENDS} scenarios deep" in refusal(tmp_path / "s0.toml")
    assert load_scenario(tmp_path / "s1.toml").steps > 0  # MAX_EXTENDS bases: allowed


def test_a_missing_system_after_merging_is_refused_saying_where_it_was_looked_for(tmp_path):
    base = write(tmp_path / "base.toml", "step_size = 0.5", "duration = 10.0")
    child = write(tmp_path / "child.toml", 'extends = "base.toml"', "seed = 1")
    message = refusal(child)
    assert message.startswith(f"{child}: missing key 'system': expected a path to an .ssd or .ssp file"), message
    assert f"neither {child} nor the scenarios it extends set it: {base.resolve()}" in message


@pytest.mark.parametrize("value, expected", [
    ('"nowhere"', "key 'extends': expected a shipped scenario (fleet-100, fleet-24, isotherm-eddy, "
                  "isotherm-eddy-random, isotherm-paper, isotherm-paper-random, rendezvous-eddy, "
                  "rendezvous-eddy-random, rendezvous-paper, rendezvous-paper-random) or a scenario file (looked for "),
    ("3", "key 'extends': expected a shipped scenario's name or a path to a scenario file, relative to this one"),
])
def test_a_wrong_extends_is_refused(tmp_path, value, expected):
    path = write(tmp_path / "t.toml", f"extends = {value}")
    message = refusal(path)
    assert message.startswith(f"{path}: {expected}"), message


# ---- --swap / --alias / --unit: the same as a [components.X] table --------------------------------------


def test_swap_options_are_component_table_overrides(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert parse_swaps(["usv_1=p.fmu"], ["usv_1.x=pos_east", "eddy.probe[2].T=temp2"], ["usv_1.hdg=deg"]) == {
        "components.usv_1.source": str(tmp_path / "p.fmu"),  # from the working directory, not the scenario's
        "components.usv_1.aliases.x": "pos_east", "components.eddy.aliases.probe[2].T": "temp2",
        "components.usv_1.units.hdg": "deg"}
    for swaps, aliases, units, expected in ((["usv_1"], [], [], "--swap 'usv_1': expected COMPONENT=FMU"),
                                            ([], ["x=pos_east"], [], "--alias 'x=pos_east': expected "
                                                                     "COMPONENT.OUR_NAME=FMU_NAME"),
                                            ([], [], ["usv_1.hdg"], "--unit 'usv_1.hdg': expected "
                                                                    "COMPONENT.FMU_NAME=UNIT")):
        with pytest.raises(ScenarioError, match=re.escape(expected)):
            parse_swaps(swaps, aliases, units)


def test_set_reaches_any_key_of_a_component_table():
    s = load_scenario("rendezvous-paper", {"components.usv_2.enabled": False, "duration": 10.0})
    assert "usv_2" not in [c.name for c in s.components]
    message = refusal("rendezvous-paper", {"components.usv_2.enabeld": False})
    assert "unknown key 'components.usv_2.enabeld' (did you mean 'enabled'?)" in message


def test_swap_on_seaair_run_equals_the_same_swap_in_a_file(tmp_path, partner_usv_fmu, monkeypatch):
    file = partner_file(tmp_path, partner_usv_fmu)
    monkeypatch.chdir(tmp_path)  # --swap's path is the working directory's
    options = ["--swap", "usv_1=PartnerUSV.fmu", *(f"--alias=usv_1.{k}={v}" for k, v in PARTNER.items())]
    assert cli.main(["run", str(file), "--trace", str(tmp_path / "file.mcap"), "-q"]) == 0
    assert cli.main(["run", "rendezvous-paper", "--set", "duration=20", *options, "--trace",
                     str(tmp_path / "cli.mcap"), "-q"]) == 0
    from_file, from_cli = read_trace(tmp_path / "file.mcap"), read_trace(tmp_path / "cli.mcap")
    messages = from_file.raw_messages("/fmu/usv_1")
    assert len(messages) == 21 and messages == from_cli.raw_messages("/fmu/usv_1")
    assert from_cli.table("/fmu/usv_1")["pos_east"][0] == pytest.approx(20.0)  # "usv_1.x0" = 20000.0 m, in km
    swap = parse_swaps(["usv_1=PartnerUSV.fmu"], [f"usv_1.{k}={v}" for k, v in PARTNER.items()])
    a, b = load_scenario(file).resolved(), load_scenario("rendezvous-paper", {"duration": 20.0, **swap}).resolved()
    assert a["components"] == b["components"] and a["connections"] == b["connections"]


def test_eval_and_batch_take_the_swap_options_too(tmp_path, partner_usv_fmu):
    parser = cli.build_parser()
    args = parser.parse_args(["eval", "rendezvous-paper", "--policy", "planner", "--swap", "usv_1=p.fmu",
                              "--alias", "usv_1.x=pos_east", "--unit", "usv_1.heading=deg"])
    assert (args.swaps, args.aliases, args.units) == (["usv_1=p.fmu"], ["usv_1.x=pos_east"], ["usv_1.heading=deg"])
    args = parser.parse_args(["batch", "rendezvous-paper", "--out", "o", "--swap", "usv_1=p.fmu"])
    assert args.swaps == ["usv_1=p.fmu"]
    swap = parse_swaps([f"usv_1={partner_usv_fmu}"], [f"usv_1.{k}={v}" for k, v in PARTNER.items()])
    sets = {"duration": 10.0, **swap}
    [run] = expand("rendezvous-paper", sets=sets)
    assert load_scenario(run.scenario, run.overrides).component("usv_1").path == partner_usv_fmu.resolve()


# ---- aliases are checked on both sides ------------------------------------------------------------------


def test_an_alias_key_that_is_no_name_of_the_role_is_refused_with_did_you_mean(tmp_path, partner_usv_fmu):
    path = partner_file(tmp_path, partner_usv_fmu, aliases={**PARTNER, "psi_comd": "heading_setpoint"})
    message = refusal(path)
    assert ("key 'components.usv_1.aliases.psi_comd': expected our name of a variable or parameter of the usv "
            "role (did you mean 'psi_cmd'?)") in message
    path = partner_file(tmp_path, partner_usv_fmu, aliases={**PARTNER, "zzz": "heading_setpoint"})
    assert "`seaair check FMU --role usv` lists them" in refusal(path)  # no close name: where to look


def test_an_alias_value_that_is_no_variable_of_the_fmu_is_refused_with_did_you_mean(tmp_path, partner_usv_fmu):
    path = partner_file(tmp_path, partner_usv_fmu, aliases={**PARTNER, "x": "pos_est"})
    message = refusal(path)
    assert ("key 'components.usv_1.aliases.x': expected a variable of PartnerUSV.fmu, by the FMU's name, got "
            "'pos_est' (did you mean 'pos_east'?)") in message


def test_aliases_may_name_role_parameters_and_parameters_the_scenario_sets(tmp_path, partner_usv_fmu):
    # T_yaw is no role parameter, but the scenario sets it for usv_1: a partner maps it to its own name
    path = partner_file(tmp_path, partner_usv_fmu, aliases={**PARTNER, "T_yaw": "T_heading"},
                        extra=("[parameters]", '"usv_1.T_yaw" = 3.0'))
    usv = load_scenario(path).component("usv_1")
    assert usv.parameters["x0"] == pytest.approx(20.0) and usv.parameters["T_yaw"] == 3.0
    assert usv.aliases["T_yaw"] == "T_heading"


def test_a_parameter_the_partner_names_otherwise_says_how_to_map_it(tmp_path, partner_usv_fmu):
    aliases = {k: v for k, v in PARTNER.items() if k != "x0"}
    message = refusal(partner_file(tmp_path, partner_usv_fmu, aliases=aliases))
    assert (f"{SCENARIOS / 'rendezvous-paper.toml'}: key 'parameters.usv_1.x0': expected a variable of "
            "PartnerUSV.fmu; map 'x0' to the FMU's name in [components.usv_1] aliases") in message


# ---- one refusal lists every problem --------------------------------------------------------------------


def test_every_problem_of_a_swap_is_listed_in_one_refusal(tmp_path, partner_usv_fmu):
    aliases = {**{k: v for k, v in PARTNER.items() if k not in ("psi_cmd", "x0")}, "psi_comd": "heading_setpoint",
               "x": "pos_est"}
    path = partner_file(tmp_path, partner_usv_fmu, aliases=aliases,
                        extra=("[parameters]", '"usv_1.speed0" = 9.0', '"usv_1.broken_reset" = 1',
                               '"usv_1.pos_north" = 1.0', '"eddy.noise_std" = -1.0'))
    message = refusal(path)
    rendezvous = SCENARIOS / "rendezvous-paper.toml"
    expected = [
        f"{path}: ",
        "key 'components.usv_1.aliases.psi_comd': expected our name of a variable or parameter of the usv role "
        "(did you mean 'psi_cmd'?)",
        "key 'components.usv_1.aliases.x': expected a variable of PartnerUSV.fmu, by the FMU's name, got 'pos_est' "
        "(did you mean 'pos_east'?)",
        f"{rendezvous}: key 'parameters.usv_1.x0': expected a variable of PartnerUSV.fmu",  # the base's key
        "key 'parameters.usv_1.speed0': expected a value in [0.0, 5.0], got 9.0",
        "key 'parameters.usv_1.broken_reset': expected a boolean value, got 1",
        "key 'parameters.usv_1.pos_north': expected a parameter or input (it is an output)",
        "key 'parameters.eddy.noise_std': expected a value in [0.0, 100.0], got -1.0",  # another component's
        "components break their role contracts:",
        "usv_1 (PartnerUSV.fmu) as usv: psi_cmd: missing",
        "usv_1 (PartnerUSV.fmu) as usv: x (as pos_est): missing",
    ]
    for piece in expected:
        assert piece in message, f"{piece!r} not in {message!r}"
    assert message.startswith(f"{path}: 9 problems:\n  - "), message


def test_the_cli_prints_every_problem_on_one_line(tmp_path, partner_usv_fmu, capsys):
    argv = ["run", "rendezvous-paper", "--swap", f"usv_1={partner_usv_fmu}", "--alias", "usv_1.psi_comd=heading",
            "--trace", str(tmp_path / "x.mcap"), "-q"]
    assert cli.main(argv) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("seaair: error: ") and "did you mean 'psi_cmd'?" in line
    assert "'parameters.usv_1.x0'" in line and "as usv: x: missing" in line
    assert not (tmp_path / "x.mcap").exists()  # refused before anything ran


# ---- the README's partner swap is a scenario that loads -------------------------------------------------


def test_the_readmes_partner_swap_loads_and_check_shows_the_same_mapping(tmp_path, partner_usv_fmu, capsys):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"```toml\n(# partner-rendezvous\.toml\n.*?)```", readme, re.S)
    assert block, "the README lost its partner swap example"
    shutil.copy(partner_usv_fmu, tmp_path / "PartnerUSV.fmu")
    s = load_scenario(write(tmp_path / "partner-rendezvous.toml", block.group(1)), {"duration": 10.0})
    usv = s.component("usv_1")
    assert usv.aliases == PARTNER and usv.parameters["x0"] == pytest.approx(20.0)
    assert s.dropped == ["eddy.probe[2].u -> usv_1.u_c", "eddy.probe[2].v -> usv_1.v_c"]
    # what its model table states, the missions read, and the FMU never gets; with it, the planner reads all three
    assert {k: usv.given[k] for k in ("U0", "U_min", "U_max", "r_max")} == {"U0": 1.5, "U_min": 0.5, "U_max": 2.5,
                                                                           "r_max": 0.1745}
    assert {"U0", "U_min", "U_max", "r_max"}.isdisjoint(usv.parameters)
    result = seaair.run(tmp_path / "partner-rendezvous.toml", policy="planner")
    assert (result.status, result.metrics["usvs_read"]) == ("ok", 3), result.error
    # one entry of it from the command line, the others kept
    changed = load_scenario(tmp_path / "partner-rendezvous.toml", {"components.usv_1.model.U0": 2})
    assert changed.component("usv_1").given["U0"] == 2.0 and changed.component("usv_1").given["U_max"] == 2.5
    aliases = [f"--alias={k}={v}" for k, v in PARTNER.items()]
    assert cli.main(["check", str(partner_usv_fmu), "--role", "usv", *aliases]) == 0
    table = capsys.readouterr().out
    assert re.search(r"^x0\s+east0\s+parameter\s+real\s+km\s+m\s+km -> m", table, re.M), table
