"""The pages of a fleet's run report (orchestrator/envs/fleet.py: tens of USVs, several UAVs), where one line,
one colour and one legend entry per vehicle stop being legible.

Everything is coloured by UAV: a UAV's trip in its colour, a USV's track in the colour of the UAV that read it
(grey when none did), and the legends name the UAVs, never the USVs. What is per USV is drawn as rows of a
raster (the read timeline, the temperature against the target) or listed in tables that spill over pages.
Tracks and series are drawn as one line collection per panel, so a hundred USVs cost about what three do.
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patheffects import withStroke
from matplotlib.ticker import MaxNLocator

from .data import RunData, Vehicle
from .figures_run import (
    PHASE_COLORS,
    UAV_PHASES,
    _phase_spans,
    _temperatures,
    _time_axis,
    _value_text,
    events_pages,
    heading_locator,
    metrics_pages,
    run_banner,
    title_page,
)
from .fleet_tables import _natural
from .maps import (
    GRID_SNAPSHOT,
    PAGE_BOTTOM,
    PAGE_TOP,
    MapFrame,
    SideColumn,
    fit_aspect,
    fleet_colors,
    lazy_frame,
    slot_aspect,
    snapshot_times,
)
from .pages import content_axes, draw_table, new_page, no_data, table_pages, wrap
from .pdf import Page
from .style import (
    UNREAD_COLOR,
    decimate,
    envelope,
    fleet_color,
    fmt,
    metric_label,
    metric_unit,
    time_scale,
)

TRACK_POINTS = 600  # per track on a fleet map: a USV sails a few km an hour, 600 points draw it smoothly
SNAPSHOT_POINTS = 250  # per track in a snapshot panel a quarter of the page wide
SERIES_POINTS = 800  # per time series of a fleet page (min/max envelope): thin overlapping lines
FIELD_ALPHA = 0.5  # the field faded, so that the tracks' colours (the UAVs') stay apart from its colours
HEATMAP_COLUMNS = 720  # time bins of a per-USV raster
LABELLED_ROWS = 40  # a raster labels every row up to this many USVs, else every k-th
MATRIX_ROWS = 6  # components of one role and parameters listed as a table with a row each, from this many
FLIGHT_EVENTS = {"launched": ("^", "take-off"), "turned_back": ("X", "turned back"), "landed": ("o", "landed"),
                 "battery_empty": ("*", "battery empty")}


# --- colours and legends --------------------------------------------------------------------------


def uav_colors(run: RunData) -> dict[str, str]:
    return {v.name: fleet_color(i) for i, v in enumerate(run.uavs)}


def reads_per_uav(run: RunData) -> dict[str, int]:
    by = run.read_by()
    return {u.name: sum(1 for r in by.values() if r == u.name) for u in run.uavs}


def uav_handles(run: RunData, lw: float = 2.0, short: bool = False) -> list[Line2D]:
    """One legend entry per UAV (with how many USVs it read) and one for the USVs no UAV read."""
    colors, counts = uav_colors(run), reads_per_uav(run)
    read = set(run.read_by())
    unread = sum(1 for u in run.usvs if u.name not in read)

    def text(n: int) -> str:
        return f"{n} read" if short else f"read {n} USV{'s' * (n != 1)}"

    out = [Line2D([], [], color=colors[u], lw=lw, label=f"{u}: {text(n)}") for u, n in counts.items()]
    out.append(Line2D([], [], color=UNREAD_COLOR, lw=lw,
                      label=f"{unread} not read" if short else f"not read: {unread} USV{'s' * (unread != 1)}"))
    return out


def _kind_handles() -> list[Line2D]:
    return [Line2D([], [], color="0.3", lw=1.3, label="USV track (its reader's colour)"),
            Line2D([], [], color="0.3", lw=1.3, ls="--", label="UAV round trip")]


def _end_handles() -> list[Line2D]:
    return [Line2D([], [], marker="o", mfc="white", mec="0.3", ls="none", label="start"),
            Line2D([], [], marker="s", color="0.3", ls="none", label="end (USV)"),
            Line2D([], [], marker="^", color="0.3", ls="none", label="end (UAV)"),
            Line2D([], [], marker="*", color="gold", mec="black", ls="none", ms=11, label="mother ship")]


def _targets_handle() -> Line2D:
    return Line2D([], [], color="0.2", ls="--", lw=0.7, label="target isotherms (one per USV)")


def _centre_label(frame: MapFrame) -> str:
    return "eddy centre" + (" and its path" if frame.centre_moves else "")


def _labels(handles: Sequence[Line2D]) -> list[str]:
    return [str(h.get_label()) for h in handles]


# --- drawing helpers ------------------------------------------------------------------------------


def _upto(v: Vehicle, t: float | None) -> int:
    return v.t.size if t is None else max(1, int(np.searchsorted(v.t, t, side="right")))


def _xy(frame: MapFrame, v: Vehicle, upto: float | None = None, points: int = TRACK_POINTS,
        start: int = 0) -> np.ndarray:
    k = _upto(v, upto)
    x, y = v.data["x"][start:k], v.data["y"][start:k]
    idx = decimate(x.size, points)
    return np.column_stack([x[idx], y[idx]]) / frame.scale


def _lines(ax: Axes, lines: list[np.ndarray], colors: list[str], lw: float, ls: str = "-", alpha: float = 1.0,
           halo: bool = False, zorder: float = 2.0) -> None:
    """Many lines as one artist; with ``halo`` on a white line a little wider, so that crossing tracks and
    the field under them do not blur them together."""
    if not lines:
        return
    if halo:
        ax.add_collection(LineCollection(lines, colors="white", linewidths=lw + 1.4, linestyles="-", alpha=0.8 * alpha,
                                         zorder=zorder - 0.01, capstyle="round"), autolim=False)
    ax.add_collection(LineCollection(lines, colors=colors, linewidths=lw, linestyles=ls, alpha=alpha, zorder=zorder),
                      autolim=False)


def _tracks(ax: Axes, frame: MapFrame, run: RunData, upto: float | None = None, lw: float = 1.3,
            points: int = TRACK_POINTS, faint_rest: bool = False, halo: bool = True) -> None:
    """Every USV's track (solid) and UAV's trip (dashed) in its colour, up to ``upto``; with ``faint_rest`` the
    rest of each faint."""
    usvs = sorted(run.usvs, key=lambda v: frame.colors[v.name] != UNREAD_COLOR)  # the unread under the read
    for vehicles, ls, width in ((usvs, "-", lw), (run.uavs, "--", lw * 1.1)):
        if faint_rest and upto is not None:
            _lines(ax, [_xy(frame, v, None, points) for v in vehicles], [frame.colors[v.name] for v in vehicles],
                   0.6, ls, alpha=0.3, zorder=1.9)
        _lines(ax, [_xy(frame, v, upto, points) for v in vehicles], [frame.colors[v.name] for v in vehicles],
               width, ls, halo=halo, zorder=2.2 if vehicles is run.uavs else 2.0)


def _ends(ax: Axes, frame: MapFrame, run: RunData, size: float = 22.0) -> None:
    s = frame.scale
    for vehicles, marker in ((run.usvs, "s"), (run.uavs, "^")):
        if not vehicles:
            continue
        colors = [frame.colors[v.name] for v in vehicles]
        x0 = [v.data["x"][0] / s for v in vehicles]
        y0 = [v.data["y"][0] / s for v in vehicles]
        ax.scatter(x0, y0, s=size, facecolors="white", edgecolors=colors, linewidths=1.1, zorder=4)
        x1 = [v.data["x"][-1] / s for v in vehicles]
        y1 = [v.data["y"][-1] / s for v in vehicles]
        big = marker == "^"  # a UAV's end: on its trip's line, so larger and outlined
        ax.scatter(x1, y1, s=size * (2.6 if big else 1.1), c=colors, marker=marker,
                   edgecolors="black" if big else "white", linewidths=0.6 if big else 0.5, zorder=4.6 if big else 4)


def _ships(ax: Axes, frame: MapFrame, run: RunData, size: float = 160.0) -> None:
    """A star where the UAVs took off from (their mother ships: each UAV's first position)."""
    s = frame.scale
    at = sorted({(round(float(v.data["x"][0]), 0), round(float(v.data["y"][0]), 0)) for v in run.uavs})
    if at:
        ax.scatter([p[0] / s for p in at], [p[1] / s for p in at], s=size, marker="*", c="gold", edgecolors="black",
                   linewidths=0.8, zorder=6)


def _targets(ax: Axes, frame: MapFrame, ext: tuple[float, float, float, float], t: float, n: int = 200,
             lw: float = 0.6) -> list[Line2D]:
    """Every USV's target isotherm at time t, thin dashed dark grey, in one contour call."""
    if frame.field is None:
        return []
    gx, gy, temp = frame.grid(ext, t, n)
    lo, hi = float(np.nanmin(temp)), float(np.nanmax(temp))
    levels = sorted({float(u.target_T) for u in run_usvs(frame) if u.target_T is not None and lo < u.target_T < hi})
    if not levels:
        return []
    s = frame.scale
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ax.contour(gx / s, gy / s, temp, levels=levels, colors="0.2", linestyles="--", linewidths=lw, alpha=0.7)
    return [_targets_handle()]


def run_usvs(frame: MapFrame) -> list[Vehicle]:
    return frame.run.usvs


def _flight_events(run: RunData, names: Sequence[str]) -> list[tuple[str, str, float, dict[str, Any]]]:
    """(event, UAV, time, fields) of the UAVs' flight events named."""
    uavs = {u.name for u in run.uavs}
    out = []
    for e in run.events_named(*names):
        f = e.get("fields", {})
        if str(f.get("agent", "")) in uavs:
            out.append((str(e["name"]), str(f["agent"]), float(e.get("time", 0.0)), f))
    return out


def _row_step(n: int) -> int:
    """Rows per label: 1 up to LABELLED_ROWS rows, else a multiple of 5 that keeps at most 25 labels."""
    return 1 if n <= LABELLED_ROWS else 5 * math.ceil(n / 125)


def _row_ticks(ax: Axes, names: list[str], colors: list[str], fontsize: float = 6.5) -> None:
    """Rows top to bottom: every name up to LABELLED_ROWS rows, else every k-th; each label in its colour."""
    n = len(names)
    rows = list(range(0, n, _row_step(n)))
    ax.set_yticks([n - 1 - i for i in rows], [names[i] for i in rows], fontsize=fontsize)
    for label, i in zip(ax.get_yticklabels(), rows):
        label.set_color(colors[i])
    ax.set_ylim(-0.6, n - 0.4)
    ax.grid(axis="y", alpha=0)


def _series(ax: Axes, items: list[tuple[np.ndarray, np.ndarray, str]], ts: float, lw: float = 0.8,
            alpha: float = 0.85, points: int = SERIES_POINTS) -> None:
    """Time series (t, y, colour) as one line collection, each by its min/max envelope; axes scaled to them."""
    lines, colors = [], []
    for t, y, c in sorted(items, key=lambda item: item[2] != UNREAD_COLOR):  # the unread under the read
        idx = envelope(y, points)
        lines.append(np.column_stack([t[idx] / ts, y[idx]]))
        colors.append(c)
    if not lines:
        return
    ax.add_collection(LineCollection(lines, colors=colors, linewidths=lw, alpha=alpha))
    ys = np.concatenate([ln[:, 1] for ln in lines])
    ys = ys[np.isfinite(ys)]
    if ys.size:
        lo, hi = float(ys.min()), float(ys.max())
        pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi) * 0.05, 1e-3)
        ax.set_ylim(lo - pad, hi + pad)


def fleet_scenario_pages(run: RunData, banner: str | None) -> list[Figure]:
    """The scenario's settings, with the parameters of the many components of one role (and the mission's
    per-USV lists) as a table with a row per component instead of a row per value."""
    components = run.resolved.get("components", {})
    components = components if isinstance(components, dict) else {}
    groups: dict[tuple[str, tuple[str, ...]], list[str]] = {}
    for comp, spec in components.items():
        params = spec.get("parameters", {}) if isinstance(spec, dict) else {}
        role = str(spec.get("role", "")) if isinstance(spec, dict) else ""
        groups.setdefault((role, tuple(sorted(params))), []).append(comp)
    usv_names = [u.name for u in run.usvs]
    per_usv = {k: v for k, v in run.mission.items()
               if isinstance(v, list) and len(v) == len(usv_names) and len(usv_names) > 1}
    rows = []
    matrices = []
    for (role, keys), names in groups.items():
        if len(names) >= MATRIX_ROWS and keys:
            matrices.append((role, list(keys), sorted(names, key=_natural)))
            continue
        for comp in names:
            spec = components[comp]
            for key, value in (spec.get("parameters", {}) if isinstance(spec, dict) else {}).items():
                rows.append([f"{comp}.{key}", wrap(_value_text(value), 34)])
    for comp, spec in components.items():
        if isinstance(spec, dict) and spec.get("aliases"):
            rows.append([f"{comp} (aliases)", wrap(_value_text(spec["aliases"]), 34)])
    for key, value in run.mission.items():
        if key not in per_usv:
            rows.append([f"mission.{key}", wrap(_value_text(value), 34)])
        else:
            rows.append([f"mission.{key}", f"one per USV: in the table of the {len(usv_names)} USVs"])
    if run.resolved.get("trace"):
        rows.append(["trace", wrap(_value_text(run.resolved["trace"]), 34)])
    figs = table_pages("Scenario parameters and mission settings", rows, [0.5, 0.5], header=["name", "value"],
                       subtitle="as resolved for this run (parameters not listed keep the FMU's start values); "
                                "the fleet's vehicles follow, a row each",
                       banner=banner, empty="the trace has no resolved scenario", columns=2)
    rank = {"usv": 0, "uav": 1}
    for role, keys, names in sorted(matrices, key=lambda m: rank.get(m[0], 2)):
        extra = [k for k in per_usv] if role == "usv" else []
        header = ["component", *keys, *(f"mission.{k}" for k in extra)]
        index = {n: i for i, n in enumerate(usv_names)}
        table = []
        for n in names:
            params = components[n].get("parameters", {})
            cells = [n, *(fmt(params.get(k), 6) if isinstance(params.get(k), float) else _value_text(params.get(k))
                          for k in keys)]
            cells += [_value_text(per_usv[k][index[n]]) if n in index else "—" for k in extra]
            table.append(cells)
        columns = 2 if len(header) <= 5 else 1
        widths = [1.0 / len(header)] * len(header)
        what = role.upper() if role in ("usv", "uav") else (role or "component")
        figs += table_pages(f"Parameters of the {len(names)} {what}s", table, widths, header=header,
                            subtitle="as resolved for this run, one row per component", banner=banner,
                            columns=columns)
    return figs


# --- maps -----------------------------------------------------------------------------------------


def fleet_map_page(run: RunData, frame: MapFrame, banner: str | None) -> Figure:
    """Every track over the temperature field at the end, in its UAV's colour; one legend entry per UAV."""
    ts, tu = time_scale(run.t_end)
    subtitle = run.eddy.field_note if run.eddy is not None else "no eddy component in this run"
    fig = new_page("Trajectories over the temperature field", subtitle, banner)
    has_field = frame.field is not None
    centre = [Line2D([], [], color="0.15", ls="-." if frame.centre_moves else "none", marker="+", mew=2,
                     label=_centre_label(frame))] if run.eddy is not None and "centre_x" in run.eddy.data else []
    handles = (uav_handles(run) + _kind_handles() + ([_targets_handle()] if has_field else []) + centre
               + _end_handles())
    side = SideColumn.for_labels(fig, _labels(handles))
    gs = fig.add_gridspec(1, 1, left=0.07, right=side.maps_right, top=PAGE_TOP, bottom=PAGE_BOTTOM)
    ax = fig.add_subplot(gs[0, 0])
    box = fit_aspect(frame.bbox, slot_aspect(fig, ax))
    t = run.t_end
    mappable = None
    if has_field:
        mappable = frame.draw_field(ax, box, t, frame.levels([box], [t]), alpha=FIELD_ALPHA)
        _targets(ax, frame, box, t)
    frame.draw_centre(ax)
    _tracks(ax, frame, run)
    _ends(ax, frame, run)
    _ships(ax, frame, run)
    frame.setup(ax, box)
    ax.set_title((f"field at the end, t = {t / ts:.4g} {tu}" if has_field else "tracks (no field drawn)")
                 + f"; {len(run.usvs)} USVs, {len(run.uavs)} UAVs")
    ax.grid(alpha=0.25)
    side.legend(fig, handles)
    if mappable is not None:
        side.colorbar(fig, mappable, "temperature [°C]")
    return fig


def fleet_geometry_page(run: RunData, frame: MapFrame, banner: str | None) -> Figure:
    """Who read whom and where: each USV where its data was all read, in its reader's colour, with a line to
    that UAV then; each USV's number at its track's end."""
    d_max = run.d_max()
    fig = new_page("Who read whom, and where",
                   "dot: a USV when all its data had been read, in the colour of the UAV that read it, and a line to "
                   "that UAV then;\nnumber: the USV's index, at its track's end; radio range d_max = "
                   f"{d_max / 1000:g} km",
                   banner)
    marks = [Line2D([], [], marker="o", color="0.6", mec="black", ls="none", ms=7, label="data read"),
             Line2D([], [], marker="X", color="0.3", ls="none", ms=8, label="UAV turned back")]
    handles = uav_handles(run) + _kind_handles() + marks + _end_handles()
    side = SideColumn.for_labels(fig, _labels(handles))
    gs = fig.add_gridspec(1, 1, left=0.07, right=side.maps_right, top=PAGE_TOP, bottom=PAGE_BOTTOM)
    ax = fig.add_subplot(gs[0, 0])
    box = fit_aspect(frame.bbox, slot_aspect(fig, ax))
    s = frame.scale
    _targets(ax, frame, box, run.t_end, lw=0.4)
    frame.draw_centre(ax)
    _tracks(ax, frame, run, lw=1.1)
    _ends(ax, frame, run, size=14.0)
    _ships(ax, frame, run)
    by, colors = run.read_by(), uav_colors(run)
    uavs = {u.name: u for u in run.uavs}
    reads = run.read_times()
    pts, cols, links, link_cols = [], [], [], []
    for usv in run.usvs:
        t_read, uav = reads.get(usv.name), by.get(usv.name, "")
        if t_read is None:
            continue
        x, y = usv.at(t_read)
        pts.append((x / s, y / s))
        cols.append(colors.get(uav, UNREAD_COLOR))
        if uav in uavs:
            ux, uy = uavs[uav].at(t_read)
            links.append(np.array([[x / s, y / s], [ux / s, uy / s]]))
            link_cols.append(colors[uav])
    _lines(ax, links, link_cols, 1.0, zorder=4.5)
    if pts:
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=38, c=cols, edgecolors="black", linewidths=0.6,
                   zorder=5)
    for _, uav, _, f in _flight_events(run, ("turned_back",)):
        if "x" in f and "y" in f:
            ax.scatter([f["x"] / s], [f["y"] / s], s=60, marker="X", c=[colors.get(uav, "0.3")], edgecolors="white",
                       linewidths=0.6, zorder=6)
    fs = 6.0 if len(run.usvs) <= 40 else 4.5
    halo = [withStroke(linewidth=1.6, foreground="white")]
    for k, usv in enumerate(run.usvs):
        x, y = usv.data["x"][-1] / s, usv.data["y"][-1] / s
        ax.annotate(str(k) if usv.name == f"usv_{k}" else usv.name, (x, y), xytext=(3, 2), textcoords="offset points",
                    fontsize=fs, color="0.15", zorder=7, path_effects=halo)
    frame.setup(ax, box)
    ax.set_title(f"{sum(1 for u in run.usvs if u.name in reads)} of {len(run.usvs)} USVs read")
    side.legend(fig, handles)
    return fig


def fleet_snapshots_page(run: RunData, frame: MapFrame, banner: str | None) -> Figure:
    """Everyone's position at nine times, coloured by UAV; a line in a UAV's colour: its radio link then."""
    ts, tu = time_scale(run.t_end)
    fig = new_page("Snapshots of the run (cf. the paper's Appendix A)",
                   "positions at nine times: start, key events, end and evenly between; solid: track so far, faint: "
                   "the rest; a line in a UAV's colour: its radio link active", banner)
    links = run.uav_link_windows()
    colors = uav_colors(run)
    gs = fig.add_gridspec(3, 3, left=0.05, right=0.83, top=0.88, bottom=0.06, wspace=0.14, hspace=0.3)
    snaps = snapshot_times(run)
    axes = [fig.add_subplot(gs[i // 3, i % 3]) for i in range(len(snaps))]
    box = fit_aspect(frame.bbox, slot_aspect(fig, axes[0]))
    levels = frame.levels([box], [t for t, _ in snaps])
    s = frame.scale
    mappable = None
    for i, ((t, what), ax) in enumerate(zip(snaps, axes)):
        if frame.field is not None:
            mappable = frame.draw_field(ax, box, t, levels, n=GRID_SNAPSHOT, alpha=FIELD_ALPHA)
        frame.draw_centre(ax, upto=t, marker_size=6)
        _tracks(ax, frame, run, upto=t, lw=0.8, points=SNAPSHOT_POINTS, faint_rest=True, halo=False)
        for vehicles, marker, size in ((run.usvs, "s", 13.0), (run.uavs, "^", 30.0)):
            if vehicles:
                at = np.array([v.at(t) for v in vehicles]) / s
                ax.scatter(at[:, 0], at[:, 1], s=size, marker=marker, c=[frame.colors[v.name] for v in vehicles],
                           edgecolors="black", linewidths=0.25, zorder=5)
        active = [(usv, uav) for usv, uav, a, b, _ in links if a <= t <= b]
        vehicles = {v.name: v for v in run.vehicles}
        segs = [np.array([vehicles[usv].at(t), vehicles[uav].at(t)]) / s for usv, uav in active
                if usv in vehicles and uav in vehicles]
        _lines(ax, segs, [colors.get(uav, "black") for usv, uav in active if usv in vehicles and uav in vehicles], 1.4,
               zorder=6)
        frame.setup(ax, box, labels=False)
        ax.set_title(f"({chr(97 + i)}) t = {t / ts:.4g} {tu}" + (f": {what}" if what else ""), fontsize=8.5)
        left, bottom = i % 3 == 0, i + 3 >= len(snaps)
        ax.tick_params(labelsize=7, labelleft=left, labelbottom=bottom)
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(MaxNLocator(nbins=4))
        if left:
            ax.set_ylabel(f"y [{frame.unit}]", fontsize=8)
        if bottom:
            ax.set_xlabel(f"x [{frame.unit}]", fontsize=8)
    handles = uav_handles(run, lw=1.6) + [
        Line2D([], [], marker="s", color="0.3", ls="none", ms=4, label="USV"),
        Line2D([], [], marker="^", color="0.3", ls="none", ms=5, label="UAV")]
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.845, 0.88), fontsize=7)
    if mappable is not None:
        cax = fig.add_axes((0.86, 0.10, 0.013, 0.35))
        fig.colorbar(mappable, cax=cax).set_label("temperature [°C]")
    return fig


# --- time series ----------------------------------------------------------------------------------


def _legend_top(fig: Figure, handles: list[Line2D], y: float = 0.85) -> None:
    """A legend in rows over the page's panels (nine entries a row: the UAVs of fleet-100 and the unread)."""
    fig.legend(handles=handles, loc="lower left", bbox_to_anchor=(0.08, y), ncol=min(len(handles), 9), fontsize=7,
               borderaxespad=0.0)


def fleet_temperature_page(run: RunData, banner: str | None) -> Figure:
    """The true temperature at each USV against its target isotherm, a row per USV, and how far each was
    off on average and how noisy its sensor was."""
    fig = new_page("Temperature at each USV against its target isotherm",
                   "left: true temperature at the vehicle minus its target, a row per USV (mean over each of "
                   f"at most {HEATMAP_COLUMNS} time bins); right: its RMS and the sensor's error σ "
                   "(measured − true)", banner)
    usvs = [u for u in run.usvs if _temperatures(run, u) is not None]
    gs = fig.add_gridspec(1, 2, width_ratios=[4.0, 1.0], left=0.08, right=0.9, top=0.84, bottom=0.08, wspace=0.06)
    ax, axr = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1])
    ts, tu = _time_axis(ax, run)
    if not usvs or run.eddy is None:
        no_data(ax, "no temperatures at the USVs in this trace")
        axr.set_axis_off()
        return fig
    t = run.eddy.data["time"]
    n = t.size
    cols = max(1, min(HEATMAP_COLUMNS, n))
    edges = np.linspace(0, n, cols + 1).astype(int)
    starts = edges[:-1]
    rows, rms, noise = [], [], []
    for u in usvs:
        _, meas, true = _temperatures(run, u)  # type: ignore[misc]
        value = true if true is not None else meas
        target = u.target_T if u.target_T is not None else float(np.nanmean(value))
        dev = np.asarray(value, dtype=float)[:n] - target
        ok = np.isfinite(dev)
        sums = np.add.reduceat(np.where(ok, dev, 0.0), starts)
        counts = np.add.reduceat(ok.astype(float), starts)
        with np.errstate(invalid="ignore", divide="ignore"):
            rows.append(np.where(counts > 0, sums / counts, np.nan))
        rms.append(float(np.sqrt(np.nanmean(dev**2))) if ok.any() else math.nan)
        noise.append(float(np.nanstd(meas - true)) if meas is not None and true is not None else math.nan)
    grid = np.vstack(rows)
    finite = np.abs(grid[np.isfinite(grid)])
    v = float(np.percentile(finite, 99)) if finite.size else 1.0
    v = v if v > 0 else 1e-3
    # row 0 (the first USV) on top, as on the read timeline
    image = ax.imshow(grid, aspect="auto", cmap="RdBu_r", vmin=-v, vmax=v, interpolation="nearest", origin="upper",
                      extent=(0.0, float(t[-1]) / ts if n else 1.0, -0.5, len(usvs) - 0.5))
    ax.set_xlim(0, max(run.t_end, 1e-9) / ts)
    colors = fleet_usv_colors(run)
    names = [u.name for u in usvs]
    _row_ticks(ax, names, [colors[u] for u in names])
    ax.set_ylabel("USV (label in the colour of the UAV that read it)")
    ax.grid(False)
    y = len(names) - 1 - np.arange(len(names))
    axr.plot(rms, y, "o", ms=3, color="black", label="RMS of true − target")
    axr.plot(noise, y, "o", ms=3, mfc="white", mec="#d62728", label="sensor error σ")
    axr.set_ylim(-0.6, len(names) - 0.4)
    axr.set_yticks(ax.get_yticks())
    axr.grid(axis="y", alpha=0)
    axr.tick_params(labelleft=False)
    axr.set_xlabel("[°C]")
    axr.set_xlim(left=0)
    axr.legend(loc="lower right", fontsize=6.5)
    cax = fig.add_axes((0.915, 0.2, 0.012, 0.55))
    fig.colorbar(image, cax=cax, extend="both").set_label("true temperature − target [°C]")
    return fig


def fleet_heading_speed_page(run: RunData, banner: str | None) -> Figure:
    fig = new_page("Heading, yaw rate, speed and battery of the USVs",
                   "each USV in the colour of the UAV that read it (grey: none); heading ψ counter-clockwise from "
                   "east; U: speed through water", banner)
    gs = fig.add_gridspec(4, 1, left=0.08, right=0.97, top=0.83, bottom=0.07, hspace=0.12)
    axes = [fig.add_subplot(gs[0, 0])]
    axes += [fig.add_subplot(gs[i, 0], sharex=axes[0]) for i in range(1, 4)]
    colors = fleet_usv_colors(run)
    ts, _ = _time_axis(axes[-1], run)
    panels: list[list[tuple[np.ndarray, np.ndarray, str]]] = [[], [], [], []]
    for usv in run.usvs:
        c = colors[usv.name]
        if usv.has("psi"):
            panels[0].append((usv.t, np.degrees(np.unwrap(np.nan_to_num(usv.data["psi"]))), c))
        if usv.has("r"):
            panels[1].append((usv.t, np.degrees(usv.data["r"]), c))
        if usv.has("U"):
            panels[2].append((usv.t, usv.data["U"], c))
        if usv.has("soc"):
            panels[3].append((usv.t, 100 * usv.data["soc"], c))
    labels = ["heading ψ, unwrapped [deg]", "yaw rate r [deg/s]", "speed U [m/s]", "state of charge [%]"]
    for ax, items, label in zip(axes, panels, labels):
        ax.set_ylabel(label)
        if items:
            _series(ax, items, ts, lw=0.7 if len(run.usvs) > 40 else 0.9)
        else:
            no_data(ax, f"no {label.split(' [')[0]} output in this trace")
    axes[0].yaxis.set_major_locator(heading_locator())
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    _legend_top(fig, uav_handles(run, lw=1.5, short=True))
    return fig


def fleet_usv_colors(run: RunData) -> dict[str, str]:
    return fleet_colors(run)


# --- reads and energy -----------------------------------------------------------------------------


def read_timeline_page(run: RunData, banner: str | None) -> Figure:
    """Which USV was read by which UAV, when: the UAVs' flight phases on top, a row per USV with its radio
    links in the UAV's colour and a diamond when all its data was read, and the USVs read so far below."""
    fig = new_page("Read timeline: which UAV read which USV, and when",
                   "top: each UAV's flight phase; middle: a row per USV, bars: its radio link with a UAV (in the "
                   "UAV's colour), diamond: all its data read;\nrow label in the colour of the UAV that read it, grey: "
                   "never read; bottom: USVs read so far",
                   banner)
    M, N = len(run.uavs), len(run.usvs)
    gs = fig.add_gridspec(3, 1, height_ratios=[min(0.25 * M + 0.4, 2.4), 5.5, 1.3], left=0.09, right=0.97,
                          top=0.83, bottom=0.07, hspace=0.08)
    ax_p = fig.add_subplot(gs[0, 0])
    ax_r = fig.add_subplot(gs[1, 0], sharex=ax_p)
    ax_c = fig.add_subplot(gs[2, 0], sharex=ax_p)
    ts, tu = _time_axis(ax_c, run)
    colors = uav_colors(run)
    # the UAVs' phases, a row each
    for j, uav in enumerate(run.uavs):
        y = M - 1 - j
        spans = _phase_spans(uav)
        if spans:
            ax_p.broken_barh([(a / ts, max(b - a, 0) / ts) for _, a, b in spans], (y - 0.4, 0.8),
                             facecolors=[PHASE_COLORS.get(p, "#eeeeee") for p, _, _ in spans], lw=0)
    _row_ticks(ax_p, [u.name for u in run.uavs], [colors[u.name] for u in run.uavs], fontsize=7)
    for name, uav, t, _ in _flight_events(run, tuple(FLIGHT_EVENTS)):
        j = next(i for i, u in enumerate(run.uavs) if u.name == uav)
        ax_p.plot(t / ts, M - 1 - j, marker=FLIGHT_EVENTS[name][0], color="black", ms=4, ls="none")
    phase_handles = [Line2D([], [], color=PHASE_COLORS[p], lw=7, label=UAV_PHASES[p]) for p in (0, 1, 2, 3, 4, 5)]
    phase_handles += [Line2D([], [], marker=m, color="black", ls="none", ms=4, label=what)
                      for m, what in FLIGHT_EVENTS.values()]
    ax_p.legend(handles=phase_handles, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=10, fontsize=6.5,
                borderaxespad=0.2, handlelength=1.5)
    ax_p.tick_params(labelbottom=False)
    # the USVs, a row each
    row = {u.name: N - 1 - i for i, u in enumerate(run.usvs)}
    bars = [(row[usv], a / ts, max(b - a, 0.0) / ts, colors.get(uav, UNREAD_COLOR))
            for usv, uav, a, b, _ in run.uav_link_windows() if usv in row]
    if bars:
        ys, lefts, widths, cs = zip(*bars)
        ax_r.barh(ys, widths, left=lefts, height=0.7, color=cs, lw=0, alpha=0.85)
    by, reads = run.read_by(), run.read_times()
    marks = [(reads[u] / ts, row[u], colors.get(by.get(u, ""), UNREAD_COLOR)) for u in row if u in reads]
    height_pt = ax_r.get_position().height * fig.get_figheight() * 72.0
    size = float(np.clip((0.9 * height_pt / max(N, 1)) ** 2, 6.0, 30.0))
    if marks:
        xs, ys, cs = zip(*marks)
        ax_r.scatter(xs, ys, s=size, marker="D", c=cs, edgecolors="black", linewidths=0.5, zorder=3)
    names = [u.name for u in run.usvs]
    _row_ticks(ax_r, names, [colors.get(by.get(n, ""), UNREAD_COLOR) for n in names])
    ax_r.set_ylabel("USV")
    ax_r.tick_params(labelbottom=False)
    step = _row_step(N)
    if step > 1:  # faint bands, a label's rows each, every other: a row can be followed across
        for k in range(0, N, 2 * step):
            ax_r.axhspan(N - 1 - k - step + 0.5, N - 1 - k + 0.5, color="0.93", lw=0, zorder=0)
    if not bars and not marks:
        ax_r.text(0.5, 0.5, "no radio links in this trace", ha="center", va="center", color="0.45",
                  transform=ax_r.transAxes)
    # how many read so far
    total = sorted(reads.values())
    for uav in run.uavs:
        times = sorted(reads[u] for u, r in by.items() if r == uav.name and u in reads)
        ax_c.step(np.r_[0.0, times, run.t_end] / ts, np.r_[0, np.arange(1, len(times) + 1), len(times)], where="post",
                  color=colors[uav.name], lw=1.1)
    ax_c.step(np.r_[0.0, total, run.t_end] / ts, np.r_[0, np.arange(1, len(total) + 1), len(total)], where="post",
              color="black", lw=1.6, label=f"all UAVs: {len(total)} of {N}")
    ax_c.axhline(N, color="0.4", ls="--", lw=0.9, label=f"all {N} USVs")
    ax_c.set_ylim(0, N * 1.08 + 0.5)
    ax_c.set_ylabel("USVs read")
    ax_c.legend(loc="upper left", fontsize=7, ncol=2)
    return fig


def _final(v: Vehicle, name: str) -> float | None:
    if not v.has(name):
        return None
    values = v.data[name][np.isfinite(v.data[name])]
    return float(values[-1]) if values.size else None


def uav_energy_page(run: RunData, banner: str | None) -> Figure:
    """Each UAV's airspeed, energy used and state of charge over time, and at the end a bar per UAV: energy
    used, distance flown, USVs read."""
    fig = new_page("UAV energy, speed and state of charge, per UAV",
                   "left: over time, each UAV in its colour (markers: take-off, turn back, landing); right: a bar per "
                   "UAV at the end of the trace", banner)
    outer = fig.add_gridspec(1, 2, width_ratios=[3.0, 1.2], left=0.08, right=0.97, top=0.82, bottom=0.09, wspace=0.2)
    gl = outer[0, 0].subgridspec(3, 1, hspace=0.14)
    gr = outer[0, 1].subgridspec(3, 1, hspace=0.62 if len(run.uavs) > 4 else 0.4)
    left = [fig.add_subplot(gl[0, 0])]
    left += [fig.add_subplot(gl[i, 0], sharex=left[0]) for i in (1, 2)]
    right = [fig.add_subplot(gr[i, 0]) for i in range(3)]
    ts, _ = _time_axis(left[-1], run)
    colors = uav_colors(run)
    for ax, name, scale, label in ((left[0], "V", 1.0, "airspeed [m/s]"),
                                   (left[1], "energy_used", 1.0, "energy used [Wh]"),
                                   (left[2], "soc", 100.0, "state of charge [%]")):
        items = [(u.t, scale * u.data[name], colors[u.name]) for u in run.uavs if u.has(name)]
        ax.set_ylabel(label)
        if items:
            _series(ax, items, ts, lw=1.2, alpha=0.95)
        else:
            no_data(ax, f"no {name} output in this trace")
    if left[2].collections:
        left[2].set_ylim(0, 105)
    uavs = {u.name: u for u in run.uavs}
    for name, uav, t, _ in _flight_events(run, tuple(FLIGHT_EVENTS)):
        v = uavs[uav]
        if v.has("energy_used"):
            e = float(np.interp(t, v.t, np.nan_to_num(v.data["energy_used"])))
            left[1].plot(t / ts, e, marker=FLIGHT_EVENTS[name][0], color=colors[uav], mec="black", mew=0.5, ms=5,
                         ls="none", zorder=4)
    for ax in left[:2]:
        ax.tick_params(labelbottom=False)
    metrics = run.metrics.get("all", {})
    energy_m = metrics.get("uav_energy_wh_per_uav") if isinstance(metrics.get("uav_energy_wh_per_uav"), dict) else {}
    dist_m = metrics.get("uav_distance_km_per_uav") if isinstance(metrics.get("uav_distance_km_per_uav"), dict) else {}
    energy = [_final(u, "energy_used") if u.has("energy_used") else energy_m.get(u.name) for u in run.uavs]
    dist = [(_final(u, "distance") or 0.0) / 1000.0 if u.has("distance") else dist_m.get(u.name) for u in run.uavs]
    counts = reads_per_uav(run)
    names = [u.name for u in run.uavs]
    bars = ((right[0], energy, "energy used [Wh]", 4), (right[1], dist, "distance flown [km]", 4),
            (right[2], [counts[n] for n in names], "USVs read", 3))
    for ax, values, label, digits in bars:
        _bars(ax, names, values, [colors[n] for n in names], label, digits)
    right[2].set_ylim(0, max([counts[n] for n in names] + [1]) * 1.25)
    handles = [Line2D([], [], color=colors[n], lw=2, label=n) for n in names]
    handles += [Line2D([], [], marker=m, color="0.4", mec="black", mew=0.5, ls="none", ms=5, label=what)
                for m, what in FLIGHT_EVENTS.values()]
    _legend_top(fig, handles)
    return fig


def _bars(ax: Axes, names: list[str], values: Sequence[float | None], colors: list[str], label: str,
          digits: int) -> None:
    x = np.arange(len(names))
    heights = [float(v) if v is not None and np.isfinite(v) else 0.0 for v in values]
    ax.bar(x, heights, color=colors, width=0.75)
    if len(names) <= 12:
        for xi, v in zip(x, values):
            ax.annotate(fmt(v, digits), (xi, float(v) if v is not None and np.isfinite(v) else 0.0),
                        xytext=(0, 1.5), textcoords="offset points", ha="center", va="bottom", fontsize=6.5)
    ax.set_xticks(x, names, rotation=45 if len(names) > 4 else 0, ha="right" if len(names) > 4 else "center",
                  fontsize=7)
    ax.set_title(label, fontsize=8.5)
    ax.grid(axis="x", alpha=0)
    top = max(heights + [0.0])
    ax.set_ylim(0, top * 1.18 if top > 0 else 1.0)
    ax.tick_params(axis="y", labelsize=7)


# --- metrics --------------------------------------------------------------------------------------


def fleet_metrics_pages(run: RunData, banner: str | None) -> list[Figure]:
    """The episode's metrics: the fleet's values on the left, a row per UAV on the right, then a row per USV
    (read by, read time, any other per-USV value) over as many pages as they need."""
    from .style import METRIC_LABELS

    metrics = run.metrics.get("all")
    if not isinstance(metrics, dict) or len(run.metrics) != 1:
        return metrics_pages(run, banner)
    uav_names = [u.name for u in run.uavs]
    usv_names = [u.name for u in run.usvs]
    scalars = {k: v for k, v in metrics.items() if not isinstance(v, dict) and k != "metrics_unavailable"}
    per_uav = {k: v for k, v in metrics.items() if isinstance(v, dict) and v and set(v) <= set(uav_names)}
    per_usv = {k: v for k, v in metrics.items() if isinstance(v, dict) and k not in per_uav}
    order = list(METRIC_LABELS)
    keys = sorted(scalars, key=lambda k: (order.index(k) if k in order else len(order), k))
    rows = [[wrap(metric_label(k, with_unit=False), 40), metric_unit(k), fmt(scalars[k])] for k in keys]
    fig = new_page("Episode metrics", "from ground truth, as the mission environment computed them at the episode's "
                   "end; left: the fleet's, right: per UAV; the USVs' follow", banner)
    ax = content_axes(fig, top=0.86, bottom=0.06, right=0.44)
    draw_table(ax, rows, [0.62, 0.14, 0.24], header=["metric", "unit", "value"], fontsize=8.5)
    if per_uav:
        axu = content_axes(fig, top=0.86, bottom=0.06, left=0.48)
        ukeys = sorted(per_uav, key=lambda k: (order.index(k) if k in order else len(order), k))
        header = ["UAV", *(wrap(metric_label(k).removeprefix("UAV "), 11) for k in ukeys)]
        table = [[n, *(fmt(per_uav[k].get(n)) for k in ukeys)] for n in uav_names]
        w = 0.86 / max(len(ukeys), 1)
        draw_table(axu, table, [0.14] + [w] * len(ukeys), header=header, fontsize=8)
    figs = [fig]
    if per_usv:
        pkeys = sorted(per_usv, key=lambda k: (order.index(k) if k in order else len(order), k))
        names = sorted({*usv_names, *(s for k in pkeys for s in per_usv[k])}, key=_natural)
        header = ["USV", *(wrap(metric_label(k), 12) for k in pkeys)]
        table = [[n, *(fmt(per_usv[k].get(n)) for k in pkeys)] for n in names]
        widths = [1.0 / (len(pkeys) + 1)] * (len(pkeys) + 1)
        figs += table_pages("Episode metrics per USV", table, widths, header=header, banner=banner, fontsize=7.5,
                            subtitle="from the episode's metrics; — : none (a USV never read has no read time)",
                            columns=4 if len(pkeys) <= 3 else 2)
    return figs


# --- the pages ------------------------------------------------------------------------------------


def fleet_pages(run: RunData) -> list[Page]:
    """Every page of a fleet's run report, in order: the run report's, each drawn for a fleet, with the read
    timeline and the UAVs' energy instead of one UAV's links and flight."""
    banner, frame = run_banner(run), lazy_frame(run)

    pages = [Page("title", f"{run.scenario_name}: run", lambda: title_page(run)),
             Page("scenario", "Scenario and mission settings", lambda: fleet_scenario_pages(run, banner))]
    if run.vehicles:
        pages.append(Page("map", "Trajectories over the temperature field",
                          lambda: fleet_map_page(run, frame(), banner)))
    if any(_temperatures(run, u) is not None for u in run.usvs):
        pages.append(Page("temperature", "Temperature against the target", lambda: fleet_temperature_page(run, banner)))
    if run.usvs:
        pages.append(Page("heading-speed", "Heading and speed", lambda: fleet_heading_speed_page(run, banner)))
    if run.uavs and run.usvs:
        pages.append(Page("rendezvous", "Who read whom, and where", lambda: fleet_geometry_page(run, frame(), banner)))
        pages.append(Page("read-timeline", "Read timeline", lambda: read_timeline_page(run, banner)))
    if run.uavs:
        pages.append(Page("uav-energy", "UAV energy", lambda: uav_energy_page(run, banner)))
    pages.append(Page("metrics", "Episode metrics", lambda: fleet_metrics_pages(run, banner)))
    pages.append(Page("events", "Event log", lambda: events_pages(run, banner)))
    if run.vehicles:
        pages.append(Page("snapshots", "Snapshots", lambda: fleet_snapshots_page(run, frame(), banner)))
    return pages
