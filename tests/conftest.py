"""Shared fixtures: the built FMUs and the shipped scenarios, located from the repository root."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
FMU_DIR = SCENARIOS / "systems" / "resources"  # where `make fmus` puts the models (the systems' SSP resources)
TEST_FMU_DIR = ROOT / "build" / "fmus" / "testing"
# our usv role's names -> the PartnerUSV fixture's (its positions are in km; it has no U0 or r_max at all)
PARTNER_ALIASES = {"psi_cmd": "heading_setpoint", "U_cmd": "speed_setpoint", "x": "pos_east", "y": "pos_north",
                   "psi": "heading", "U": "speed"}


def partner_scenario(tmp: Path, partner: Path, *, name: str = "partner", duration: float = 10.0,
                     parameters: dict[str, float] | None = None) -> Path:
    """The isotherm system with usv_0 swapped for the FMU file `partner` (PartnerUSV's names; usv_1 and usv_2
    off), steps of 0.5 s; `parameters` are more [parameters] entries (fault injection, e.g. crash_at_time)."""
    params = {"usv_0.east0": 0.22, "usv_0.north0": 0.02, "usv_0.heading0": 0.5, "usv_0.speed0": 1.5,
              **(parameters or {})}
    lines = [f"name = {json.dumps(name)}", f"system = {json.dumps(str(SCENARIOS / 'systems' / 'isotherm.ssd'))}",
             "step_size = 0.5", f"duration = {duration!r}", "[parameters]",
             *(f"{json.dumps(k)} = {v!r}" for k, v in params.items()), "[components.usv_0]",
             f"source = {json.dumps(str(partner))}",
             "aliases = { " + ", ".join(f"{k} = {json.dumps(v)}" for k, v in PARTNER_ALIASES.items()) + " }",
             "[components.usv_1]", "enabled = false", "[components.usv_2]", "enabled = false"]
    path = tmp / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def inline_table(table: dict[str, object]) -> str:
    """A TOML inline table of strings or numbers."""
    return "{ " + ", ".join(f"{json.dumps(k)} = {json.dumps(v)}" for k, v in table.items()) + " }"


def swapped_scenario(tmp: Path, shipped: str, component: str, fmu: Path, *, name: str,
                     parameters: dict[str, object], aliases: dict[str, str] | None,
                     units: dict[str, str] | None, model: dict[str, object] | None = None) -> Path:
    """A shipped scenario (its system, if it names one, by absolute path) with `component` swapped for the FMU
    file `fmu`, under `aliases`, `units` and `model`, and `parameters` added to its [parameters]."""
    text = (SCENARIOS / f"{shipped}.toml").read_text(encoding="utf-8")
    system = next((line for line in text.splitlines() if line.startswith("system = ")), None)
    if system is not None:  # a fleet's system is generated
        text = text.replace(system, f"system = {json.dumps(str(SCENARIOS / json.loads(system.split('=', 1)[1])))}")
    text = text.replace(f'name = "{shipped}"', f'name = "{name}"')
    text = text.replace("[parameters]\n", "[parameters]\n" + "".join(f'"{k}" = {json.dumps(v)}\n'
                                                                     for k, v in parameters.items()), 1)
    table = [f"[components.{component}]", f"source = {json.dumps(str(fmu))}"]
    table += [f"aliases = {inline_table(aliases)}"] if aliases else []
    table += [f"units = {inline_table(units)}"] if units else []
    table += [f"model = {inline_table(model)}"] if model else []
    path = tmp / f"{name}.toml"
    path.write_text(text + "\n" + "\n".join(table) + "\n", encoding="utf-8")
    return path


def built_fmu(name: str) -> Path:
    path = (TEST_FMU_DIR / name.removeprefix("testing/") if name.startswith("testing/") else FMU_DIR / name)
    path = path.with_name(path.name + ".fmu")
    if not path.exists():
        pytest.fail(f"{path} is missing: build the FMUs first with `make fmus`")
    return path


@pytest.fixture(scope="session")
def eddy_fmu() -> Path:
    return built_fmu("Eddy")


@pytest.fixture(scope="session")
def eddy128_fmu() -> Path:
    return built_fmu("Eddy128")


@pytest.fixture(scope="session")
def usv_fmu() -> Path:
    return built_fmu("USV")


@pytest.fixture(scope="session")
def uav_fmu() -> Path:
    return built_fmu("UAV")


# Test fixtures written the way other exporters write FMUs (fmus/testing, built into build/fmus/testing/).
@pytest.fixture(scope="session")
def partner_usv_fmu() -> Path:
    return built_fmu("testing/PartnerUSV")


@pytest.fixture(scope="session")
def counter3_fmu() -> Path:
    return built_fmu("testing/Counter3")
