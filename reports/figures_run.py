"""The pages of a run report: what was run, how well the vehicles tracked their isotherms, how they
moved, how the UAV met the USVs (mission 2), the episode's metrics and events, and the maps."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from .data import RunData, Vehicle
from .fleet_tables import fleet_fmu_rows
from .fleet_tables import mission_name as fleet_mission_name
from .labels import Label, vertical_labels
from .maps import geometry_page, lazy_frame, map_page, snapshots_page
from .pages import add_banner, content_axes, draw_table, new_page, no_data, table_pages, wrap
from .pdf import Page
from .style import METRIC_LABELS, RASTER_POINTS, decimate, envelope, fmt, metric_label, metric_unit, time_scale

UAV_PHASES = {0: "on deck", 1: "take-off", 2: "outbound", 3: "inbound", 4: "landed", 5: "battery empty"}
PHASE_COLORS = {0: "#d9d9d9", 1: "#fdae6b", 2: "#9ecae1", 3: "#a1d99b", 4: "#bdbdbd", 5: "#fb6a4a"}
MISSION_NAMES = {"isotherm": "isotherm tracking (mission 1)", "rendezvous": "sea–air rendezvous (mission 2)",
                 None: "plain co-simulation (inputs at their start values, no policy)"}
MAX_EVENTS = 400
USVS_PER_PAGE = 4


def run_banner(run: RunData) -> str | None:
    return None if run.complete else f"INCOMPLETE: {run.problem or 'the trace could not be read in full'}"


def run_pages(run: RunData) -> list[Page]:
    """Every page of a run report, in order; pages with nothing to show are left out."""
    banner, frame = run_banner(run), lazy_frame(run)
    pages = [Page("title", f"{run.scenario_name}: run", lambda: title_page(run)),
             Page("scenario", "Scenario and mission settings", lambda: scenario_pages(run, banner))]
    if run.vehicles:
        pages.append(Page("map", "Trajectories over the temperature field", lambda: map_page(run, frame(), banner)))
    if any(_has_cross_track(run, u) for u in run.usvs):  # mission 1, and mission 2's USVs until they are read
        pages.append(Page("cross-track", "Cross-track distance", lambda: cross_track_page(run, banner)))
    probed = [u for u in run.usvs if _temperatures(run, u) is not None]
    for k in range(0, len(probed), USVS_PER_PAGE):
        group = probed[k:k + USVS_PER_PAGE]
        pages.append(Page("temperature", "Measured and true temperature",
                          lambda group=group: temperature_page(run, group, banner)))
    if run.usvs:
        pages.append(Page("heading-speed", "Heading and speed", lambda: heading_speed_page(run, banner)))
    if run.uavs and run.usvs:
        pages.append(Page("rendezvous", "UAV and USV paths", lambda: geometry_page(run, frame(), banner)))
        pages.append(Page("links", "Distances and radio links", lambda: links_page(run, banner)))
    if run.uavs:
        pages.append(Page("uav", "UAV flight and energy", lambda: uav_page(run, banner)))
    pages.append(Page("metrics", "Episode metrics", lambda: metrics_pages(run, banner)))
    pages.append(Page("events", "Event log", lambda: events_pages(run, banner)))
    if run.vehicles:
        pages.append(Page("snapshots", "Snapshots", lambda: snapshots_page(run, frame(), banner)))
    return pages


# --- title and scenario ---------------------------------------------------------------------------


def _fmt_seconds(value: str | float | None) -> str:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return "—"
    return f"{v:.3g} s" if v < 120 else f"{v:.0f} s ({v / 60:.1f} min)"


def title_rows(run: RunData) -> list[list[str]]:
    r = run.resolved
    info = run.run_info
    seed = run.invocation.get("seed") or run.seeds.get("scenario") or str(r.get("seed", "—"))
    status = info.get("status", "not recorded: the run did not finish its trace")
    if info.get("error"):
        status += f" — {info['error']}"
    wall = (f"{info.get('wall_start_utc', '?')} to {info.get('wall_end_utc', '?')} "
            f"({_fmt_seconds(info.get('wall_elapsed_s'))})" if info else "not recorded")
    versions = ", ".join(f"{k} {v}" for k, v in run.versions.items()) or "not recorded"
    rows = [
        ["Trace", run.path.name],
        ["Scenario", run.scenario_name],
        ["Scenario file", Path(str(r.get("path"))).name if r.get("path") else "—"],
        ["System", Path(str(r.get("system"))).name if r.get("system") else "—"],
        ["Mission", _mission_name(run)],
        ["Policy", run.policy or "none"],
        ["Seed", str(seed)],
        ["Master", f"{r.get('algorithm', '?')}, step {fmt(r.get('step_size'), 6)} s, duration "
                   f"{fmt(r.get('duration'), 8)} s; simulated to t = {run.t_end:.8g} s"],
        ["Simulated start (UTC)", run.trace_info.get("start_time_utc", r.get("start_time", "—"))],
        ["Run status", status],
        ["Wall clock", wall],
        ["Attachments", ", ".join(run.attachments) or "none"],
        ["Eddy field", run.eddy.field_note if run.eddy is not None else "no eddy component"],
        ["Versions", versions],
    ]
    return [[k, wrap(v, 120)] for k, v in rows]


def _mission_name(run: RunData) -> str:
    if run.is_fleet and run.kind is not None:
        return fleet_mission_name(run)
    return MISSION_NAMES.get(run.kind, str(run.kind))


def fmu_rows(run: RunData) -> list[list[str]]:
    roles = {v.name: v.role for v in run.vehicles}
    if run.eddy is not None:
        roles[run.eddy.name] = "eddy"
    rows = []
    for name, ident in run.fmus.items():
        comp = run.resolved.get("components", {}).get(name, {})
        role = comp.get("role") or roles.get(name, "—")
        rows.append([name, str(role), str(ident.get("model", "?")), str(ident.get("fmi_version", "?")),
                     str(ident.get("guid", "?")), str(ident.get("sha256", "?")),
                     wrap(f"{Path(str(ident.get('path', '?'))).name}; {ident.get('generation_tool', '')}", 26)])
    return rows


def title_page(run: RunData) -> Figure:
    fig = new_page(f"Run report — {run.scenario_name}", run.description)
    top = 0.88
    if not run.complete or run.notes:
        lines = ([f"INCOMPLETE: {run.problem or 'the trace could not be read in full'}"] if not run.complete else [])
        lines += [f"Note: {n}" for n in run.notes]
        text = wrap("\n".join(lines), 150)
        color = "#b30000" if not run.complete else "#8a5a00"
        fig.text(0.04, top, text, fontsize=9, va="top", color="white" if not run.complete else "black",
                 fontweight="bold" if not run.complete else "normal",
                 bbox={"boxstyle": "round,pad=0.5", "facecolor": color if not run.complete else "#fff1cc",
                       "edgecolor": color})
        top -= 0.03 * (text.count("\n") + 1) + 0.03
        if not run.complete:
            add_banner(fig, "INCOMPLETE TRACE")
    ax = content_axes(fig, top=top, bottom=0.03)
    used = draw_table(ax, title_rows(run), [0.17, 0.83], fontsize=8, bold_first=True)
    y = 1.0 - used - 0.04
    ax.text(0.0, y, "FMUs (identity as recorded in the trace)", fontsize=9, fontweight="bold", va="top",
            transform=ax.transAxes)
    if run.is_fleet:  # one row per FMU, naming the components that run it
        rows, widths = fleet_fmu_rows(run), [0.11, 0.045, 0.055, 0.03, 0.225, 0.395, 0.14]
    else:
        rows, widths = fmu_rows(run), [0.07, 0.045, 0.055, 0.03, 0.245, 0.415, 0.14]
    draw_table(ax, rows or [["(no FMU record in the trace)"] + [""] * 6], widths,
               header=["component", "role", "model", "FMI", "GUID", "SHA-256", "file; tool"], fontsize=7,
               mono=(4, 5), top=y - 0.035)
    return fig


def _value_text(value: Any) -> str:
    if isinstance(value, (dict, list)):
        return json.dumps(value, sort_keys=True)
    return fmt(value, 8) if isinstance(value, float) else str(value)


def scenario_pages(run: RunData, banner: str | None) -> list[Figure]:
    rows = []
    for comp, spec in run.resolved.get("components", {}).items():
        params = spec.get("parameters", {}) if isinstance(spec, dict) else {}
        for key, value in params.items():
            rows.append([f"{comp}.{key}", wrap(_value_text(value), 34)])
        if isinstance(spec, dict) and spec.get("aliases"):
            rows.append([f"{comp} (aliases)", wrap(_value_text(spec["aliases"]), 34)])
    for key, value in run.mission.items():
        rows.append([f"mission.{key}", wrap(_value_text(value), 34)])
    for key, value in run.applied_otherwise().items():  # a trained policy's own settings, a family's draws
        rows.append([f"mission.{key} (as run)", wrap(_value_text(value), 34)])
    for key in ("trace",):
        if run.resolved.get(key):
            rows.append([key, wrap(_value_text(run.resolved[key]), 34)])
    return table_pages("Scenario parameters and mission settings", rows, [0.5, 0.5], header=["name", "value"],
                       subtitle="as resolved for this run (parameters not listed keep the FMU's start values); "
                                "(as run): a mission setting the run had otherwise, a trained policy's own",
                       banner=banner, empty="the trace has no resolved scenario", columns=2)


# --- time series helpers --------------------------------------------------------------------------


def _colors(run: RunData) -> dict[str, str]:
    from .style import vehicle_color

    out = {v.name: vehicle_color("usv", i) for i, v in enumerate(run.usvs)}
    out.update({v.name: vehicle_color("uav", i) for i, v in enumerate(run.uavs)})
    return out


def _time_axis(ax: Axes, run: RunData) -> tuple[float, str]:
    ts, tu = time_scale(run.t_end)
    ax.set_xlabel(f"simulation time [{tu}]")
    ax.set_xlim(0, max(run.t_end, 1e-9) / ts)
    ax.xaxis.set_major_locator(time_locator(tu))
    return ts, tu


def time_locator(unit: str) -> MaxNLocator:
    """Six to eight ticks on a page-wide time axis, at steps a clock reads (10, 20, 30, 60 min; 0.5, 1 h):
    each tick costs a report milliseconds to draw, and the default's ten say no more."""
    steps = [1, 2, 2.5, 5, 10] if unit == "h" else [1, 2, 3, 5, 6, 10]
    return MaxNLocator(nbins=7, steps=steps)


def _plot(ax: Axes, t: np.ndarray, y: np.ndarray, ts: float, **kw: Any) -> None:
    idx = envelope(y)  # min/max per run of samples: as drawn from every sample, at a fraction of the cost
    ax.plot(t[idx] / ts, y[idx], **kw)


def _has_cross_track(run: RunData, usv: Vehicle) -> bool:
    a = run.agents.get(usv.name, {})
    return "cross_track_m" in a and bool(np.isfinite(a["cross_track_m"]).any())


def _temperatures(run: RunData, usv: Vehicle) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None] | None:
    if run.eddy is None or not usv.probe:
        return None
    meas = run.eddy.data.get(f"{usv.probe}.T")
    true = run.eddy.data.get(f"{usv.probe}.T_true")
    if meas is None and true is None:
        return None
    return run.eddy.data["time"], meas, true


def _event_lines(ax: Axes, run: RunData, names: tuple[str, ...], ts: float) -> list[Label]:
    """Dotted lines at these events; their labels, for :func:`vertical_labels` to place."""
    labels = []
    for e in run.events_named(*names):
        ax.axvline(float(e["time"]) / ts, color="0.35", lw=0.8, ls=":")
        labels.append(Label(float(e["time"]) / ts, e["name"].replace("_", " ")))
    return labels


# --- mission 1 ------------------------------------------------------------------------------------


def cross_track_page(run: RunData, banner: str | None) -> Figure:
    until = "; each USV until the UAV has read it" if run.uavs else ""
    fig = new_page("Cross-track distance to the target isotherm",
                   f"true signed distance (from ground truth) at each decision; grey band: ± tolerance{until}", banner)
    gs = fig.add_gridspec(2, 2, width_ratios=[3.2, 1], left=0.09, right=0.97, top=0.86, bottom=0.08,
                          hspace=0.3, wspace=0.18)
    ax, axh, axa, axt = (fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, 0]),
                         fig.add_subplot(gs[1, 1]))
    colors = _colors(run)
    tol = run.tolerance()
    ts, tu = _time_axis(ax, run)
    _time_axis(axa, run)
    if tol:
        ax.axhspan(-tol, tol, color="0.85", alpha=0.6, lw=0, label=f"± tolerance ({tol:g} m)")
        axa.axhline(tol, color="0.4", lw=1.0, ls="--", label=f"tolerance ({tol:g} m)")
    ax.axhline(0.0, color="black", lw=0.7)
    acquired = {str(e.get("fields", {}).get("agent")): float(e["time"]) for e in run.events_named("acquired")}
    finite = [run.agents[u.name]["cross_track_m"] for u in run.usvs if "cross_track_m" in run.agents.get(u.name, {})]
    allv = np.concatenate(finite) if finite else np.zeros(1)
    allv = allv[np.isfinite(allv)]
    n_bins = int(np.clip(allv.size / max(len(finite), 1) / 6, 8, 40))
    edges = np.linspace(allv.min(), allv.max(), n_bins + 1) if allv.size and np.ptp(allv) > 0 else n_bins
    summary = []
    for usv in run.usvs:
        a = run.agents.get(usv.name, {})
        if "cross_track_m" not in a:
            continue
        t, e = a["time"], a["cross_track_m"]
        c = colors[usv.name]
        _plot(ax, t, e, ts, color=c, label=usv.name)
        _plot(axa, t, np.abs(e), ts, color=c, label=usv.name)
        t_acq = acquired.get(usv.name)
        if t_acq is not None:
            for axis in (ax, axa):
                axis.axvline(t_acq / ts, color=c, lw=0.9, ls=":")
        after = e[t >= t_acq] if t_acq is not None else e
        after = after[np.isfinite(after)]
        if after.size:
            axh.hist(after, bins=edges, orientation="horizontal", histtype="stepfilled", alpha=0.3, color=c)
            axh.hist(after, bins=edges, orientation="horizontal", histtype="step", color=c)
        m = run.metrics.get(usv.name, run.metrics.get("all", {}) if len(run.usvs) == 1 else {})
        summary.append([usv.name, _short(m.get("cross_track_mean_m")), _short(m.get("cross_track_rms_m")),
                        _short(m.get("cross_track_max_m")), _short(m.get("within_tolerance_frac")),
                        _short(t_acq if t_acq is not None else m.get("acquire_time_s"))])
    ax.set_ylabel("cross-track distance [m]\n(+: core side)")
    ax.set_title("signed (dotted: isotherm acquired)")
    ax.legend(loc="upper right", ncol=2)
    axh.set_ylim(ax.get_ylim())
    axh.set_xlabel("decisions after acquisition")
    axh.set_title("distribution after acquisition")
    axh.tick_params(labelleft=False)
    axa.set_yscale("log")
    if tol:
        axa.set_ylim(bottom=max(axa.get_ylim()[0], tol / 100))
    axa.set_ylabel("|cross-track distance| [m]")
    axa.set_title("magnitude, log scale")
    axa.legend(loc="upper right", ncol=2)
    axt.set_axis_off()
    axt.text(0.0, 1.0, "after acquisition (episode metrics)", fontsize=8, fontweight="bold", va="top",
             transform=axt.transAxes)
    names = ["mean [m]", "RMS [m]", "max [m]", "within tol. [—]", "acquired at [s]"]
    table = [[name] + [row[i + 1] for row in summary] for i, name in enumerate(names)]
    w = 0.62 / max(len(summary), 1)
    draw_table(axt, table, [0.38] + [w] * len(summary), header=[""] + [row[0] for row in summary], fontsize=7.5,
               top=0.9)
    return fig


def _short(value: object) -> str:
    """Cell text without exponents for the sizes met here (metres to kilometres, seconds to hours)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value):
        return f"{value:.0f}" if abs(value) >= 100 else f"{value:.3g}"
    return "—"


def temperature_page(run: RunData, usvs: list[Vehicle], banner: str | None) -> Figure:
    fig = new_page("Measured and true temperature at each USV",
                   "dots: sensor reading (with noise); line: true temperature at the vehicle; dashed: target "
                   "isotherm", banner)
    gs = fig.add_gridspec(len(usvs), 1, left=0.08, right=0.97, top=0.86, bottom=0.08, hspace=0.35)
    colors = _colors(run)
    ax0 = None
    for i, usv in enumerate(usvs):
        ax = fig.add_subplot(gs[i, 0], sharex=ax0)
        ax0 = ax0 or ax
        data = _temperatures(run, usv)
        assert data is not None
        t, meas, true = data
        ts, _ = _time_axis(ax, run)
        c = colors[usv.name]
        if meas is not None:
            idx = decimate(t.size, 5000)
            label = "measured"
            if true is not None:
                err = meas - true
                label += f" (error σ = {np.nanstd(err):.3g} °C)"
            # thousands of noisy dots: an image in the page, not one vector marker each
            ax.plot(t[idx] / ts, meas[idx], ".", ms=1.5, alpha=0.35, color=c, label=label,
                    rasterized=bool(meas[idx].size > RASTER_POINTS))
        if true is not None:
            _plot(ax, t, true, ts, color="black", lw=1.1, label="true")
        if usv.target_T is not None:
            ax.axhline(usv.target_T, color="#d62728", lw=1.2, ls="--", label=f"target {usv.target_T:.3f} °C")
        ax.set_ylabel("temperature [°C]")
        ax.set_title(f"{usv.name} ({usv.probe} of {run.eddy.name if run.eddy else 'eddy'})")
        ax.legend(loc="upper right", ncol=3, markerscale=6)
        if true is not None and np.isfinite(true).any():
            lo, hi = np.nanpercentile(true, [1, 99])
            if usv.target_T is not None:
                lo, hi = min(lo, usv.target_T), max(hi, usv.target_T)
            noise = np.nanstd(meas - true) if meas is not None else 0.0
            pad = max(3 * noise, 0.15 * (hi - lo), 1e-3)
            ax.set_ylim(lo - pad, hi + pad)
        if i < len(usvs) - 1:
            ax.set_xlabel("")
    return fig


def heading_speed_page(run: RunData, banner: str | None) -> Figure:
    fig = new_page("Heading, yaw rate, speed and battery of the USVs",
                   "heading ψ counter-clockwise from east; U: speed through water, SOG: speed over ground", banner)
    gs = fig.add_gridspec(4, 1, left=0.08, right=0.97, top=0.86, bottom=0.07, hspace=0.12)
    axes = [fig.add_subplot(gs[0, 0])]
    axes += [fig.add_subplot(gs[i, 0], sharex=axes[0]) for i in range(1, 4)]
    colors = _colors(run)
    ts, _ = _time_axis(axes[-1], run)
    for usv in run.usvs:
        c = colors[usv.name]
        t = usv.t
        if usv.has("psi"):
            # Unwrapped, so a vehicle circling the eddy shows a steady ramp (360 deg a lap), not jumps.
            psi = np.degrees(np.unwrap(np.nan_to_num(usv.data["psi"])))
            _plot(axes[0], t, psi, ts, color=c, label=usv.name)
        if usv.has("r"):
            _plot(axes[1], t, np.degrees(usv.data["r"]), ts, color=c, lw=0.6, label=usv.name)
        if usv.has("U"):
            _plot(axes[2], t, usv.data["U"], ts, color=c, label=f"{usv.name} U")
        if usv.has("sog"):
            _plot(axes[2], t, usv.data["sog"], ts, color=c, ls=":", label=f"{usv.name} SOG")
        if usv.has("soc"):
            _plot(axes[3], t, 100 * usv.data["soc"], ts, color=c, label=usv.name)
    labels = ["heading ψ, unwrapped [deg]", "yaw rate r [deg/s]", "speed [m/s]", "state of charge [%]"]
    for ax, label in zip(axes, labels):
        ax.set_ylabel(label)
        if not ax.lines:
            no_data(ax, f"no {label.split(' [')[0]} output in this trace")
        elif ax is axes[0] or ax is axes[2]:
            ax.legend(loc="upper right", ncol=min(6, len(ax.lines)), fontsize=7)
    axes[0].yaxis.set_major_locator(heading_locator())
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    return fig


def heading_locator() -> MaxNLocator:
    """Ticks for angles in degrees at any span: at least three, on 15, 30, 45 or 90 degrees (times ten)."""
    return MaxNLocator(nbins=6, steps=[1, 1.5, 3, 4.5, 9, 10], min_n_ticks=3)


# --- mission 2 ------------------------------------------------------------------------------------


def _distance(usv: Vehicle, uav: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    t = uav.t
    ux, uy = uav.data["x"], uav.data["y"]
    x = np.interp(t, usv.t, usv.data["x"])
    y = np.interp(t, usv.t, usv.data["y"])
    return t, np.hypot(ux - x, uy - y)


def _phase_spans(uav: Vehicle) -> list[tuple[int, float, float]]:
    if not uav.has("phase"):
        return []
    phase = np.nan_to_num(uav.data["phase"], nan=-1).astype(int)
    t = uav.t
    change = np.flatnonzero(np.diff(phase)) + 1
    starts = np.r_[0, change]
    ends = np.r_[change, phase.size - 1]
    return [(int(phase[a]), float(t[a]), float(t[b])) for a, b in zip(starts, ends)]


def links_page(run: RunData, banner: str | None) -> Figure:
    fig = new_page("Distances from the UAV to the USVs, radio links and data read",
                   "link windows: from link start to link end or all data read", banner)
    gs = fig.add_gridspec(3, 1, height_ratios=[2.2, 1.2, 1.4], left=0.08, right=0.97, top=0.86, bottom=0.07,
                          hspace=0.14)
    ax_d = fig.add_subplot(gs[0, 0])
    ax_l = fig.add_subplot(gs[1, 0], sharex=ax_d)
    ax_q = fig.add_subplot(gs[2, 0], sharex=ax_d)
    colors = _colors(run)
    uav = run.uavs[0]
    ts, tu = _time_axis(ax_q, run)
    d_max = run.d_max()
    windows = run.link_windows()
    reads = run.read_times()
    for usv in run.usvs:
        t, d = _distance(usv, uav)
        _plot(ax_d, t, d / 1000.0, ts, color=colors[usv.name], label=f"{usv.name}")
        for a, b in windows.get(usv.name, []):
            ax_d.axvspan(a / ts, b / ts, color=colors[usv.name], alpha=0.15, lw=0)
    ax_d.axhline(d_max / 1000.0, color="black", ls="--", lw=1.0, label=f"radio range d_max = {d_max / 1000:g} km")
    ax_d.set_yscale("log")
    ax_d.set_ylabel("distance UAV–USV [km]")
    ax_d.legend(loc="upper right", ncol=4)
    # Timeline: the UAV's phases on top, each USV's link windows and read time below.
    rows = ["UAV phase"] + [u.name for u in run.usvs]
    for phase, a, b in _phase_spans(uav):
        ax_l.broken_barh([(a / ts, max(b - a, 0) / ts)], (len(rows) - 1 - 0.4, 0.8),
                         facecolors=PHASE_COLORS.get(phase, "#eeeeee"))
        if (b - a) > 0.04 * max(run.t_end, 1e-9):
            ax_l.text((a + b) / 2 / ts, len(rows) - 1, UAV_PHASES.get(phase, str(phase)), ha="center", va="center",
                      fontsize=7)
    for i, usv in enumerate(run.usvs):
        y = len(rows) - 2 - i
        spans = [(a / ts, max(b - a, 0) / ts) for a, b in windows.get(usv.name, [])]
        if spans:
            ax_l.broken_barh(spans, (y - 0.3, 0.6), facecolors=colors[usv.name], alpha=0.8)
        if usv.name in reads:
            ax_l.plot(reads[usv.name] / ts, y, marker="D", color="black", ms=6, ls="none")
    ax_l.set_yticks(range(len(rows)), list(reversed(rows)))
    ax_l.set_ylim(-0.6, len(rows) - 0.4)
    ax_l.grid(axis="y", alpha=0)
    ax_l.legend(handles=[Line2D([], [], marker="D", color="black", ls="none", label="all data read"),
                         Line2D([], [], color="0.5", lw=6, alpha=0.8, label="link active")],
                loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=7, ncol=2, borderaxespad=0.2)
    for usv in run.usvs:
        a = run.agents.get(usv.name, {})
        if "data_left" in a and np.isfinite(a["data_left"]).any():
            t = np.r_[0.0, a["time"]]
            q = np.r_[1.0, a["data_left"]]
            if usv.name in reads:
                t, q = np.r_[t, run.t_end], np.r_[q, 0.0]
            ax_q.step(t / ts, 100 * q, where="post", color=colors[usv.name], label=usv.name)
    ax_q.set_ylabel("data left [%]")
    ax_q.set_ylim(-5, 105)
    if ax_q.lines:
        ax_q.legend(loc="lower left", ncol=4)
    else:
        no_data(ax_q, "no data_left in the agents' records")
    for ax in (ax_d, ax_l):
        ax.tick_params(labelbottom=False)
    return fig


def uav_page(run: RunData, banner: str | None) -> Figure:
    uav = run.uavs[0]
    fig = new_page(f"{uav.name}: flight, energy and state of charge",
                   "background: flight phase; dotted lines: launch, turn back, landing; solid: a USV's data read",
                   banner)
    gs = fig.add_gridspec(3, 1, left=0.08, right=0.92, top=0.86, bottom=0.07, hspace=0.12)
    axes = [fig.add_subplot(gs[0, 0])]
    axes += [fig.add_subplot(gs[i, 0], sharex=axes[0]) for i in (1, 2)]
    ts, _ = _time_axis(axes[-1], run)
    t = uav.t
    spans = _phase_spans(uav)
    for ax in axes:
        for phase, a, b in spans:
            if phase in (1, 2, 3, 5):
                ax.axvspan(a / ts, b / ts, color=PHASE_COLORS[phase], alpha=0.35, lw=0)
    if uav.has("V"):
        _plot(axes[0], t, uav.data["V"], ts, color="black", label="airspeed V")
    axes[0].set_ylabel("airspeed [m/s]")
    if uav.has("distance"):
        _plot(axes[1], t, uav.data["distance"] / 1000.0, ts, color="black", label="distance flown")
    if uav.has("range_left"):
        _plot(axes[1], t, uav.data["range_left"] / 1000.0, ts, color="#1f77b4", ls="--",
              label="range left at best-range speed")
    axes[1].set_ylabel("distance [km]")
    if uav.has("energy_used"):
        _plot(axes[2], t, uav.data["energy_used"], ts, color="#d62728", label="energy used")
    axes[2].set_ylabel("energy used [Wh]", color="#d62728")
    if uav.has("soc"):
        twin = axes[2].twinx()
        _plot(twin, t, 100 * uav.data["soc"], ts, color="#2ca02c", label="state of charge")
        twin.set_ylabel("state of charge [%]", color="#2ca02c")
        twin.set_ylim(0, 105)
        twin.grid(False)
        lines = axes[2].lines + twin.lines
        axes[2].legend(lines, [str(ln.get_label()) for ln in lines], loc="center left")
    for ax in axes[:2]:
        if ax.lines:
            ax.legend(loc="upper right")
        ax.tick_params(labelbottom=False)
    colors = _colors(run)
    reads = run.read_times()
    for ax in axes:
        labels = _event_lines(ax, run, ("launched", "turned_back", "reserve_return", "landed", "battery_empty"), ts)
        for usv, t_read in reads.items():
            ax.axvline(t_read / ts, color=colors.get(usv, "0.3"), lw=1.2, ls="-", alpha=0.8)
    labels += [Label(t_read / ts, f"{usv} read", colors.get(usv, "0.3")) for usv, t_read in reads.items()]
    vertical_labels(axes[0], labels)  # once, on the top panel
    handles = [Line2D([], [], color=PHASE_COLORS[p], lw=8, alpha=0.5, label=UAV_PHASES[p]) for p in (1, 2, 3)]
    # above the panel, where it hides no event label
    axes[0].legend(handles=axes[0].lines[:1] + handles, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=4,
                   fontsize=7, borderaxespad=0.3)
    return fig


# --- metrics and events ---------------------------------------------------------------------------


def metrics_pages(run: RunData, banner: str | None) -> list[Figure]:
    """The episode's metrics: one column per agent (mission 1) or one value column, and per-USV metrics
    (read times, closest approach) as a second table with one column per USV."""
    if not run.metrics:
        reason = ("a plain run has no mission metrics" if run.kind is None
                  else "the trace ends before the episode's metrics were written")
        return table_pages("Episode metrics", [], [1.0], banner=banner, empty=reason)
    cols = [a for a in run.metrics if a != "all"]
    if "all" in run.metrics and len(cols) != 1:  # with one agent "all" repeats its column
        cols.append("all")
    scalar_keys: list[str] = []
    dict_keys: list[str] = []
    unavailable: dict[str, str] = {}  # metric -> why the run could not compute it ("all" last: its reasons merged)
    for a in cols:
        for k, v in run.metrics[a].items():
            if k == "metrics_unavailable":
                unavailable.update(v if isinstance(v, dict) else {})
                continue
            keys = dict_keys if isinstance(v, dict) else scalar_keys
            if k not in keys:
                keys.append(k)
    order = list(METRIC_LABELS)
    scalar_keys.sort(key=lambda k: (order.index(k) if k in order else len(order), k))
    rows = [[metric_label(k, with_unit=False), metric_unit(k)] + [fmt(run.metrics[a].get(k)) for a in cols]
            for k in scalar_keys]
    header = ["metric", "unit"] + (cols if len(cols) > 1 else ["value"])
    fig = new_page("Episode metrics", "from ground truth, as the mission environment computed them at the "
                   "episode's end", banner)
    ax = content_axes(fig, top=0.86, bottom=0.06)
    rest = 0.5 / max(len(header) - 2, 1)
    used = draw_table(ax, rows, [0.3, 0.08] + [min(rest, 0.16)] * (len(header) - 2), header=header, fontsize=9)
    if dict_keys:
        subs = sorted({s for a in cols for k in dict_keys for s in run.metrics[a].get(k, {})})
        rows2 = []
        for a in cols:
            for k in dict_keys:
                values = run.metrics[a].get(k, {})
                label = metric_label(k, with_unit=False) + (f" ({a})" if len(cols) > 1 else "")
                rows2.append([label, metric_unit(k)] + [fmt(values.get(s)) for s in subs])
        rest = 0.5 / max(len(subs), 1)
        draw_table(ax, rows2, [0.3, 0.08] + [min(rest, 0.16)] * len(subs), header=["per USV", "unit"] + subs,
                   fontsize=9, top=1.0 - used - 0.05)
    if unavailable:  # a partner FMU without an output a metric needs: say which, and why, under the tables
        fig.text(0.04, 0.05, wrap("Not available: " + "; ".join(f"{metric_label(k, with_unit=False)} ({why})"
                                                                for k, why in unavailable.items()), 150),
                 fontsize=8, color="0.3", va="top")
    return [fig]


def events_pages(run: RunData, banner: str | None) -> list[Figure]:
    ts, tu = time_scale(run.t_end)
    events = run.events[:MAX_EVENTS]
    rows = [[f"{float(e.get('time', 0.0)):.6g}", str(e.get("level", "")), str(e.get("name", "")),
             wrap(str(e.get("message", "")), 95)] for e in events]
    subtitle = f"{len(run.events)} events (simulation time in s)"
    if len(run.events) > MAX_EVENTS:
        subtitle += f"; the first {MAX_EVENTS} are listed"
    return table_pages("Event log", rows, [0.1, 0.08, 0.14, 0.68], header=["time [s]", "level", "event", "message"],
                       subtitle=subtitle, banner=banner, empty="no events recorded")
