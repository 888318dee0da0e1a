"""Run reports at fleet size (reports/figures_fleet.py): a short fleet trace (10 USVs, 2 UAVs) reports without
warnings; its map's legend names each UAV once and no USV, the USVs' tracks take the colour of the UAV that read
them (grey when none did); the read timeline and the per-UAV energy pages exist and draw what the trace says."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.colors import to_hex

from seaair.orchestrator.trace import read_trace
from seaair.reports import make_report
from seaair.reports.data import RunData, load_run
from seaair.reports.figures_fleet import (
    fleet_map_page,
    fleet_snapshots_page,
    read_timeline_page,
    uav_energy_page,
)
from seaair.reports.fleet_tables import fleet_fmu_rows
from seaair.reports.maps import MapFrame
from seaair.reports.style import UNREAD_COLOR, fleet_color

# fleet-24 cut to 10 USVs, 2 UAVs and an hour of 5 s steps, with a radio range that reaches the USVs early on
SMALL = {"fleet.usvs": 10, "fleet.uavs": 2, "duration": 3600.0, "step_size": 5.0, "mission.sample_rate": 0.2,
         "mission.d_max": 20000.0}


@pytest.fixture(scope="module")
def fleet_trace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from seaair.agents.policy import load_policy
    from seaair.orchestrator.envs import make
    from seaair.orchestrator.runner import run_mission
    from seaair.orchestrator.scenario import load_scenario

    path = tmp_path_factory.mktemp("fleet") / "fleet-small.mcap"
    env = make(load_scenario("fleet-24", SMALL))
    result = run_mission(env, load_policy("planner", env), path)
    assert result.status == "ok", result.error
    return path


@pytest.fixture(scope="module")
def run(fleet_trace: Path) -> RunData:
    return load_run(read_trace(fleet_trace))


def _reader_color(run: RunData, usv: str) -> str:
    index = {u.name: k for k, u in enumerate(run.uavs)}
    uav = run.read_by().get(usv)
    return fleet_color(index[uav]) if uav is not None else UNREAD_COLOR


def _legend_labels(fig) -> list[str]:
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def test_a_small_fleet_reports_without_warnings(fleet_trace: Path, tmp_path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = make_report(fleet_trace, tmp_path / "fleet.pdf")
    assert result.warnings == []
    assert result.complete
    titles = result.page_titles
    for page in ("Trajectories over the temperature field", "Who read whom, and where", "Read timeline",
                 "UAV energy", "Episode metrics", "Snapshots"):
        assert page in titles
    # a page a USV is the single-UAV layout; a fleet gets one raster page for all of them
    assert titles.count("Temperature against the target") == 1
    assert "Measured and true temperature" not in titles and "Distances and radio links" not in titles


def test_the_trace_says_who_read_whom(run: RunData):
    assert run.is_fleet
    by = run.read_by()
    assert by, "the planner reads some USVs within the hour"
    assert set(by.values()) <= {"uav_0", "uav_1"}
    recorded = run.metrics["all"]["read_by"]
    assert {u: v for u, v in recorded.items() if v is not None} == by
    links = run.uav_link_windows()
    # every read ends a link of the UAV that read it
    for usv, uav in by.items():
        assert any(u == usv and a == uav and read for u, a, _, _, read in links)


def test_the_map_legend_names_each_uav_once_and_no_usv(run: RunData):
    frame = MapFrame(run)
    fig = fleet_map_page(run, frame, None)
    labels = _legend_labels(fig)
    assert len(run.usvs) == 10 and len(run.uavs) == 2
    for uav in ("uav_0", "uav_1"):
        assert sum(label.startswith(f"{uav}:") for label in labels) == 1
    assert not any(label.startswith("usv_") for label in labels)
    assert len(labels) < 20  # the UAVs, the unread, and what the marks mean: not one entry a vehicle
    # the USVs' tracks in their reader's colour (grey: unread), the UAVs' trips in their own
    for usv in run.usvs:
        assert frame.colors[usv.name] == _reader_color(run, usv.name)
    for k, uav in enumerate(run.uavs):
        assert frame.colors[uav.name] == fleet_color(k)
    drawn = {to_hex(c) for coll in fig.axes[0].collections if isinstance(coll, LineCollection)
             for c in coll.get_colors()}
    assert {frame.colors[v.name] for v in run.vehicles} <= drawn
    snapshots = fleet_snapshots_page(run, frame, None)
    assert not any(label.startswith("usv_") for label in _legend_labels(snapshots))


def test_the_read_timeline_has_a_row_per_usv_and_a_mark_per_read(run: RunData):
    fig = read_timeline_page(run, None)
    ax_phase, ax_rows, ax_count = fig.axes[:3]
    assert [t.get_text() for t in ax_phase.get_yticklabels()] == ["uav_0", "uav_1"]
    assert [t.get_text() for t in ax_rows.get_yticklabels()] == [u.name for u in run.usvs]
    bars = [p for p in ax_rows.patches if p.get_height() == pytest.approx(0.7)]  # barh's links
    assert len(bars) == len(run.uav_link_windows())
    marks = ax_rows.collections[-1].get_offsets()
    assert len(marks) == len(run.read_by())
    # a row's label in the colour of the UAV that read it
    for label in ax_rows.get_yticklabels():
        assert to_hex(label.get_color()) == _reader_color(run, label.get_text())
    # the total read by the end is what the metrics say
    total = ax_count.lines[len(run.uavs)]
    assert total.get_ydata()[-1] == run.metrics["all"]["usvs_read"]


def test_the_energy_page_has_a_bar_per_uav(run: RunData):
    fig = uav_energy_page(run, None)
    energy_bars = fig.axes[3]
    heights = [p.get_height() for p in energy_bars.patches]
    expected = run.metrics["all"]["uav_energy_wh_per_uav"]
    assert heights == pytest.approx([expected[u.name] for u in run.uavs], rel=1e-6, abs=1e-6)
    assert [t.get_text() for t in energy_bars.get_xticklabels()] == ["uav_0", "uav_1"]
    # one energy curve per UAV over time
    curves = [c for c in fig.axes[1].collections if isinstance(c, LineCollection)]
    assert len(curves) == 1 and len(curves[0].get_segments()) == 2
    assert np.isclose(max(seg[:, 1].max() for seg in curves[0].get_segments()), max(expected.values()))


def test_the_title_page_lists_an_fmu_once_for_all_its_components(run: RunData):
    rows = fleet_fmu_rows(run)
    assert len(rows) == 3  # the eddy, the USVs, the UAVs
    assert any(r[0].startswith("usv_0 … usv_9") and r[1] == "usv" for r in rows)
    assert any(r[0].startswith("uav_0 … uav_1") and r[1] == "uav" for r in rows)
