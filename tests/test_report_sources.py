"""What a report knows comes from its single sources: the eddy field it draws is the run's own Eddy FMU
(not a copy of its equations), found again when the trace has moved, and left out with a note when the
FMU is gone; roles, probes and mission defaults come from the orchestrator."""
from __future__ import annotations

import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS

from seaair.orchestrator.envs.settings import IsothermSettings, RendezvousSettings
from seaair.orchestrator.fmu import describe
from seaair.orchestrator.master import ComponentSpec, Master
from seaair.orchestrator.roles import role_of
from seaair.orchestrator.runner import run_plain
from seaair.orchestrator.scenario import load_scenario
from seaair.orchestrator.trace import read_trace
from seaair.reports import make_report
from seaair.reports.data import RunData, _role, load_run
from seaair.reports.figures_run import title_page
from seaair.reports.maps import MapFrame

DURATION = 120.0  # s: the isotherm-eddy centre drifts 6 m, a change of about 1e-4 degC at the USVs


def _scenario_file(folder: Path, extra: str = "") -> Path:
    """isotherm-eddy (a drifting Gaussian eddy) with its system by absolute path, plus `extra` TOML."""
    text = (SCENARIOS / "isotherm-eddy.toml").read_text()
    system = 'system = "systems/isotherm.ssd"'
    assert system in text
    text = text.replace(system, f'system = "{SCENARIOS / "systems" / "isotherm.ssd"}"')
    path = folder / "isotherm-eddy-variant.toml"
    path.write_text(text + "\n" + extra)
    return path


def _run(scenario: Path | str, trace: Path) -> Path:
    result = run_plain(load_scenario(scenario, {"duration": DURATION}), trace)
    assert result.status == "ok", result.error
    return trace


@pytest.fixture(scope="module")
def eddy_trace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _run("isotherm-eddy", tmp_path_factory.mktemp("sources") / "isotherm-eddy.mcap")


def _drawn_vs_recorded(run: RunData) -> tuple[float, int]:
    """Largest |field the report draws - T_true the run's FMU output| at the vehicles, over every recorded
    time t > 0, and how many values were compared."""
    assert run.eddy is not None and run.eddy.field is not None
    t = run.eddy.data["time"]
    worst, count = 0.0, 0
    for usv in run.usvs:
        recorded = run.eddy.data[f"{usv.probe}.T_true"]
        for k in range(1, t.size):
            assert usv.t[k] == t[k]
            drawn = run.eddy.field.temperature(usv.data["x"][k], usv.data["y"][k], float(t[k]))
            worst = max(worst, abs(float(drawn) - float(recorded[k])))
            count += 1
    return worst, count


def test_drawn_field_is_what_the_fmu_output_at_the_vehicles(eddy_trace: Path) -> None:
    run = load_run(read_trace(eddy_trace))
    worst, count = _drawn_vs_recorded(run)
    assert count == 3 * DURATION and worst <= 1e-12
    # The comparison can tell times apart: the drift alone moves the field by far more than that.
    field = run.eddy.field
    usv = run.usvs[0]
    x, y = usv.data["x"][-1], usv.data["y"][-1]
    assert abs(float(field.temperature(x, y, DURATION)) - float(field.temperature(x, y, 0.0))) > 1e-6
    assert "the run's Eddy FMU" in run.eddy.field_note and not run.notes


def test_map_grid_is_the_fmu_stepped_like_the_run(eddy_trace: Path) -> None:
    """The grid a map draws at t > 0 against the Eddy FMU run on its own by the master, stepped from the
    start to t with the scenario's step, its probes set to the grid's points."""
    run = load_run(read_trace(eddy_trace))
    frame = MapFrame(run)
    t, n = 90.0, 4
    gx, gy, drawn = frame.grid(frame.bbox, t, n)
    spec = run.resolved["components"]["eddy"]
    master = Master([ComponentSpec("eddy", Path(spec["source"]), spec["parameters"])],
                    step_size=run.resolved["step_size"])
    try:
        master.start()
        master.step(int(round(t / run.resolved["step_size"])))
        points = list(zip(gx.ravel(), gy.ravel()))
        probes = describe(spec["source"]).variables
        per_call = sum(1 for name in probes if re.fullmatch(r"probe\[\d+\]\.x", name))
        expected = []
        for i in range(0, len(points), per_call):
            batch = points[i:i + per_call]
            master.set({f"eddy.probe[{j + 1}].{q}": p[c] for j, p in enumerate(batch) for c, q in enumerate("xy")})
            values = master.get([f"eddy.probe[{j + 1}].T_true" for j in range(len(batch))])
            expected += [values[f"eddy.probe[{j + 1}].T_true"] for j in range(len(batch))]
    finally:
        master.close()
    assert np.max(np.abs(drawn.ravel() - np.array(expected))) <= 1e-12
    assert np.max(np.abs(drawn - frame.grid(frame.bbox, 0.0, n)[2])) > 1e-6  # t matters


def test_field_follows_a_decimated_eddy(tmp_path: Path) -> None:
    """An eddy that steps every third communication step is ahead of the others between its steps; the
    drawn field is what it output then, not the field at the recorded time."""
    trace = _run(_scenario_file(tmp_path, "[components.eddy]\ndecimation = 3\n"), tmp_path / "decimated.mcap")
    worst, count = _drawn_vs_recorded(load_run(read_trace(trace)))
    assert count and worst <= 1e-12


def _moved_run(tmp_path: Path, source: Path, rebuilt: bool) -> Path:
    """A run whose eddy FMU was a copy (rebuilt: the same model, another file) that is gone afterwards,
    as when the trace is read on another machine."""
    folder = tmp_path / "elsewhere"
    folder.mkdir()
    copy = folder / "Eddy.fmu"
    if rebuilt:
        with zipfile.ZipFile(source) as src, zipfile.ZipFile(copy, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                dst.writestr(item, src.read(item))
            dst.writestr("documentation/rebuilt.txt", "same GUID, other bytes")
        assert describe(copy).guid == describe(source).guid and describe(copy).sha256 != describe(source).sha256
    else:
        shutil.copy(source, copy)
    trace = _run(_scenario_file(tmp_path, f'[components.eddy]\nsource = "{copy}"\n'), tmp_path / "moved.mcap")
    copy.unlink()
    return trace


def test_moved_trace_finds_the_same_fmu_in_the_system(tmp_path: Path, eddy_fmu: Path) -> None:
    run = load_run(read_trace(_moved_run(tmp_path, eddy_fmu, rebuilt=False)))
    assert run.eddy is not None and run.eddy.field is not None
    assert "of the scenario's system isotherm.ssd" in run.eddy.field_note
    worst, _ = _drawn_vs_recorded(run)
    assert worst <= 1e-12


def test_missing_fmu_gives_a_report_without_the_field(tmp_path: Path, eddy_fmu: Path) -> None:
    trace = _moved_run(tmp_path, eddy_fmu, rebuilt=True)
    run = load_run(read_trace(trace))
    assert run.eddy is not None and run.eddy.field is None and MapFrame(run).field is None
    note = next(n for n in run.notes if "not drawn" in n)
    assert str(tmp_path / "elsewhere" / "Eddy.fmu") in note and "is absent" in note
    assert "another build" in note  # the system's Eddy.fmu: same GUID, other SHA-256, so not taken
    title = " ".join(" ".join(t.get_text().split()) for t in title_page(run).texts)
    assert f"Note: {note}" in title  # said on the title page, not only on the map
    result = make_report(trace, tmp_path / "moved.pdf")
    assert not result.warnings, result.warnings
    assert "Trajectories over the temperature field" in result.page_titles


def test_reports_hold_no_copy_of_the_eddy_equations(eddy_fmu: Path) -> None:
    """No profile (exp of the Gaussian, the cone's slope) and none of the Eddy FMU's own parameter names
    in reports/: the field can only come from the FMU."""
    params = {v.name for v in describe(eddy_fmu).variables.values() if v.causality == "parameter" and "_" in v.name}
    assert {"drift_u", "T_core", "wiggle_amp"} <= params
    for path in sorted((ROOT / "reports").glob("*.py")):
        text = path.read_text()
        assert not re.search(r"\bexp\s*\(", text), f"{path.name} evaluates an exponential"
        used = sorted(p for p in params if re.search(rf"\b{re.escape(p)}\b", text))
        assert not used, f"{path.name} names the Eddy FMU's parameters {used}"


def test_roles_probes_and_mission_defaults_come_from_the_orchestrator(eddy_trace: Path) -> None:
    run = load_run(read_trace(eddy_trace))
    recorded = {name: spec["role"] for name, spec in run.resolved["components"].items()}
    assert {v.name: v.role for v in run.vehicles} == {n: r for n, r in recorded.items() if r in ("usv", "uav")}
    assert run.eddy is not None and recorded[run.eddy.name] == "eddy"
    wired = {src.partition(".")[0]: dst.partition(".")[2].rpartition(".")[0]
             for src, dst, *_ in run.resolved["connections"]
             if src.endswith(".x") and dst.startswith(f"{run.eddy.name}.")}
    assert {u.name: u.probe for u in run.usvs} == wired and len(set(wired.values())) == 3
    # The recorded role wins over the name; a trace without one falls back to the shipped naming.
    assert _role("boat", {"role": "usv"}) == "usv" and _role("usv_0", {"role": None}) is None
    assert _role("uav_3", None) == role_of("uav_3") == "uav"
    # What the [mission] block leaves out is the settings' default, as the environment applied it.
    mission = run.resolved["mission"]
    assert mission.pop("tolerance_m") != IsothermSettings.tolerance_m
    assert run.tolerance() == IsothermSettings.tolerance_m
    assert "d_max" not in mission and run.d_max() == RendezvousSettings.d_max
