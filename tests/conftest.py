"""Shared fixtures: the built FMUs and the shipped scenarios, located from the repository root."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
FMU_DIR = SCENARIOS / "systems" / "resources"  # where `make fmus` puts the models (the systems' SSP resources)
TEST_FMU_DIR = ROOT / "build" / "fmus" / "testing"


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
