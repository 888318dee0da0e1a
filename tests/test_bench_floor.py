"""The benchmarks' C floor (fmus/bench/c_floor.c, driven by bench/c_floor.py; built by `make fmus`): over
rendezvous-eddy (currents and positions both ways) its FMUs end every communication step on the master's
values, bit for bit, stepped one at a time or many per call, and after a restart; a missing link shows."""
from __future__ import annotations

import importlib.util
from types import ModuleType

import pytest
from conftest import ROOT

from seaair.orchestrator.scenario import load_scenario

STEPS = 100


def _module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("c_floor", ROOT / "bench" / "c_floor.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def c_floor() -> ModuleType:
    mod = _module()
    try:
        mod.load_library()
    except FileNotFoundError as exc:  # a checkout built before the floor existed, or not built at all
        pytest.skip(str(exc))
    return mod


@pytest.fixture
def masters():
    scenario = load_scenario("rendezvous-eddy")
    ref, held = scenario.master(native=False), scenario.master(native=False)
    ref.start()
    held.start()
    yield scenario, ref, held
    ref.close()
    held.close()


def test_the_floor_follows_the_master_at_every_step(c_floor, masters):
    scenario, ref, held = masters
    floor = c_floor.CFloor(held, scenario.connections)
    names = c_floor.real_outputs(ref)
    for k in range(STEPS):
        ref.step()
        floor.run(1)
        assert c_floor.same_values(ref.get(names), held.get(names)), f"step {k + 1}"
    at_end = ref.get(names)
    floor.restart()
    floor.run(STEPS)  # many steps in one call, from the start again
    assert c_floor.same_values(at_end, held.get(names))
    assert at_end["usv_0.x"] != 7811.0 and at_end["eddy.probe[1].u"] != 0.0  # moving, with currents


def test_a_missing_link_shows(c_floor, masters):
    """The comparison can fail: without eddy.probe[1].u -> usv_0.u_c the floor's run goes elsewhere."""
    scenario, ref, held = masters
    links = [c for c in scenario.connections if (c.end_element, c.end_connector) != ("usv_0", "u_c")]
    assert len(links) == len(scenario.connections) - 1
    floor = c_floor.CFloor(held, links)
    names = c_floor.real_outputs(ref)
    ref.step(STEPS)
    floor.run(STEPS)
    assert not c_floor.same_values(ref.get(names), held.get(names))


def test_links_the_floor_cannot_copy_are_refused(c_floor, masters):
    scenario, _, held = masters
    with pytest.raises(ValueError, match="does not step"):
        c_floor.CFloor(held, scenario.connections, components=["eddy"])
