"""Plan-view pages of a run: tracks over the temperature field, the rendezvous geometry (the paper's
Figure 22) and a sequence of snapshots (the paper's Appendix A)."""
from __future__ import annotations

import warnings

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator

from .data import RunData, Vehicle
from .pages import new_page, no_data
from .style import FIELD_CMAP, decimate, length_scale, time_scale, vehicle_color

GRID_MAP = 260
GRID_SNAPSHOT = 120


class MapFrame:
    """The shared geometry of a run's maps: extent [m], display unit, colours and field levels."""

    def __init__(self, run: RunData):
        self.run = run
        xs, ys = [], []
        for v in run.vehicles:
            xs.append(v.data["x"][np.isfinite(v.data["x"])])
            ys.append(v.data["y"][np.isfinite(v.data["y"])])
        if run.eddy is not None and "centre_x" in run.eddy.data:
            xs.append(run.eddy.data["centre_x"])
            ys.append(run.eddy.data["centre_y"])
        x = np.concatenate(xs) if xs else np.zeros(1)
        y = np.concatenate(ys) if ys else np.zeros(1)
        if not x.size:
            x, y = np.zeros(1), np.zeros(1)
        span = max(float(x.max() - x.min()), float(y.max() - y.min()), 50.0)
        pad = 0.08 * span
        self.extent = (float(x.min()) - pad, float(x.max()) + pad, float(y.min()) - pad, float(y.max()) + pad)
        self.scale, self.unit = length_scale(np.r_[self.extent[0], self.extent[1], self.extent[2], self.extent[3]])
        self.colors = {v.name: vehicle_color(v.role, i) for i, v in enumerate(run.usvs)}
        self.colors.update({v.name: vehicle_color(v.role, i) for i, v in enumerate(run.uavs)})
        self.field = run.eddy.field if run.eddy is not None else None
        self.levels: np.ndarray | None = None
        if self.field is not None:
            lo, hi = np.inf, -np.inf
            for t in (0.0, run.t_end / 2, run.t_end):
                _, _, temp = self.field.grid(self.extent, t, 80)
                lo, hi = min(lo, float(np.nanmin(temp))), max(hi, float(np.nanmax(temp)))
            self.levels = MaxNLocator(nbins=18).tick_values(lo, hi)

    @property
    def steady(self) -> bool:
        f = self.field
        return f is None or (f.drift_u == 0 and f.drift_v == 0 and (f.wiggle_amp == 0 or f.wiggle_omega == 0))

    def setup(self, ax: Axes, labels: bool = True) -> None:
        s = self.scale
        ax.set_xlim(self.extent[0] / s, self.extent[1] / s)
        ax.set_ylim(self.extent[2] / s, self.extent[3] / s)
        ax.set_aspect("equal", adjustable="box")
        if labels:
            ax.set_xlabel(f"x (east) [{self.unit}]")
            ax.set_ylabel(f"y (north) [{self.unit}]")

    def draw_field(self, ax: Axes, t: float, n: int = GRID_MAP, alpha: float = 1.0):
        """Filled temperature contours at time t; returns the mappable for a colour bar (or None)."""
        if self.field is None or self.levels is None:
            return None
        gx, gy, temp = self.field.grid(self.extent, t, n)
        s = self.scale
        cs = ax.contourf(gx / s, gy / s, temp, levels=self.levels, cmap=FIELD_CMAP, alpha=alpha, extend="both")
        return cs

    def draw_targets(self, ax: Axes, t: float, n: int = GRID_MAP, lw: float = 1.6) -> list[Line2D]:
        """Each USV's target isotherm at time t, dashed in its colour; returns legend handles."""
        handles: list[Line2D] = []
        if self.field is None:
            return handles
        gx, gy, temp = self.field.grid(self.extent, t, n)
        s = self.scale
        seen: set[float] = set()
        lo, hi = float(np.nanmin(temp)), float(np.nanmax(temp))
        for usv in self.run.usvs:
            target = usv.target_T
            if target is None or not lo < target < hi:
                continue
            color = self.colors[usv.name] if len(self.run.usvs) > 1 else "black"
            key = round(target, 6)
            if key in seen and len(self.run.usvs) == 1:
                continue
            seen.add(key)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ax.contour(gx / s, gy / s, temp, levels=[target], colors=[color], linestyles="--", linewidths=lw)
            handles.append(Line2D([], [], color=color, ls="--", lw=lw,
                                  label=f"target isotherm {target:.2f} °C" + (f" ({usv.name})" if len(self.run.usvs) > 1
                                                                             else "")))
        return handles

    def draw_centre(self, ax: Axes, upto: float | None = None, marker_size: float = 9) -> list[Line2D]:
        eddy = self.run.eddy
        if eddy is None or "centre_x" not in eddy.data or not eddy.data["time"].size:
            return []
        t = eddy.data["time"]
        k = t.size if upto is None else max(1, int(np.searchsorted(t, upto, side="right")))
        cx, cy = eddy.data["centre_x"][:k] / self.scale, eddy.data["centre_y"][:k] / self.scale
        idx = decimate(cx.size, 1000)
        moved = np.hypot(cx[-1] - cx[0], cy[-1] - cy[0]) > 1e-9
        if moved:
            ax.plot(cx[idx], cy[idx], color="0.15", lw=1.2, ls="-.")
        ax.plot(cx[-1], cy[-1], marker="+", color="0.1", ms=marker_size, mew=2, ls="none")
        return [Line2D([], [], color="0.15", ls="-." if moved else "none", marker="+", mew=2,
                       label="eddy centre" + (" and its path" if moved else ""))]

    def draw_track(self, ax: Axes, v: Vehicle, upto: float | None = None, lw: float = 1.4, ends: bool = True,
                   label: bool = True, faint_rest: bool = False) -> None:
        t = v.t
        k = t.size if upto is None else max(1, int(np.searchsorted(t, upto, side="right")))
        x, y = v.data["x"] / self.scale, v.data["y"] / self.scale
        color = self.colors[v.name]
        ls = "--" if v.role == "uav" else "-"
        if faint_rest and k < t.size:
            idx = decimate(t.size, 1500)
            ax.plot(x[idx], y[idx], color=color, lw=0.6, alpha=0.25, ls=ls)
        idx = decimate(k, 3000)
        ax.plot(x[:k][idx], y[:k][idx], color=color, lw=lw, ls=ls, label=v.name if label else None)
        if ends:
            ax.plot(x[0], y[0], marker="o", mfc="white", mec=color, mew=1.5, ms=6, ls="none")
            ax.plot(x[k - 1], y[k - 1], marker="s" if v.role == "usv" else "^", color=color, ms=6, ls="none",
                    mec="white", mew=0.6)

    def draw_probe_points(self, ax: Axes):
        """For an eddy we cannot reconstruct: the temperature each vehicle measured, as coloured points."""
        eddy = self.run.eddy
        if eddy is None:
            return None
        xs, ys, temps = [], [], []
        for v in self.run.vehicles:
            col = eddy.data.get(f"{v.probe}.T") if v.probe else None
            if col is None:
                col = eddy.data.get(f"{v.probe}.T_true") if v.probe else None
            if col is None:
                continue
            n = min(col.size, v.t.size)
            idx = decimate(n, 1500)
            xs.append(v.data["x"][:n][idx])
            ys.append(v.data["y"][:n][idx])
            temps.append(col[:n][idx])
        if not xs:
            return None
        return ax.scatter(np.concatenate(xs) / self.scale, np.concatenate(ys) / self.scale, c=np.concatenate(temps),
                          cmap=FIELD_CMAP, s=7, zorder=3, linewidths=0)


def _endpoint_handles() -> list[Line2D]:
    return [Line2D([], [], marker="o", mfc="white", mec="0.3", ls="none", label="start"),
            Line2D([], [], marker="s", color="0.3", ls="none", label="end (USV)"),
            ]


def map_page(run: RunData, frame: MapFrame, banner: str | None) -> Figure:
    """Trajectories over the temperature field: at start and end (one panel if the field is steady)."""
    ts, tu = time_scale(run.t_end)
    two = frame.field is not None and not frame.steady
    subtitle = (run.eddy.field_note if run.eddy is not None else "no eddy component in this run")
    fig = new_page("Trajectories over the temperature field", subtitle, banner)
    if two:
        axes = [fig.add_axes((0.06, 0.12, 0.38, 0.72)), fig.add_axes((0.50, 0.12, 0.38, 0.72))]
        times = [0.0, run.t_end]
        titles = ["field at t = 0", f"field at t = {run.t_end / ts:.3g} {tu} (end)"]
    else:
        axes = [fig.add_axes((0.08, 0.10, 0.62, 0.76))]
        times = [run.t_end]
        titles = ["steady field" if frame.field is not None else "measured temperature along the tracks"]
    mappable = None
    handles: list[Line2D] = []
    for ax, t, title in zip(axes, times, titles):
        if frame.field is not None:
            mappable = frame.draw_field(ax, t)
            handles = frame.draw_targets(ax, t)
        else:
            for v in run.vehicles:
                frame.draw_track(ax, v, lw=0.6, ends=False, label=False)
            mappable = frame.draw_probe_points(ax)
        centre = frame.draw_centre(ax, upto=t)
        for v in run.vehicles:
            frame.draw_track(ax, v, upto=None if frame.field is not None else None)
        frame.setup(ax)
        ax.set_title(title)
        ax.grid(alpha=0.25)
    legend_ax = axes[-1]
    veh = [Line2D([], [], color=frame.colors[v.name], ls="--" if v.role == "uav" else "-", label=v.name)
           for v in run.vehicles]
    extra = _endpoint_handles() + ([Line2D([], [], marker="^", color="0.3", ls="none", label="end (UAV)")]
                                   if run.uavs else [])
    legend_ax.legend(handles=veh + handles + centre + extra, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                     borderaxespad=0.0, fontsize=8)
    if mappable is not None:
        x0 = 0.90 if two else 0.72
        cax = fig.add_axes((x0 + (0.0 if two else 0.0), 0.12, 0.012, 0.35))
        cb = fig.colorbar(mappable, cax=cax)
        cb.set_label("temperature [°C]" if frame.field is not None else "measured temperature [°C]")
    if not run.vehicles:
        no_data(axes[0], "no vehicle positions in this trace")
    return fig


def geometry_page(run: RunData, frame: MapFrame, banner: str | None) -> Figure:
    """Mission 2: the UAV's round trip and the USVs' paths, with where each USV was read (paper Fig. 22)."""
    ts, tu = time_scale(run.t_end)
    fig = new_page("UAV and USV paths, read positions (cf. the paper's Figure 22)",
                   "filled dots: USV at the moment its data was read; dashed circle: radio range d_max there; "
                   "thin line: to the UAV at that moment", banner)
    ax = fig.add_axes((0.07, 0.09, 0.62, 0.78))
    handles = frame.draw_targets(ax, run.t_end, lw=0.9) if frame.field is not None else []
    centre = frame.draw_centre(ax)
    for v in run.vehicles:
        frame.draw_track(ax, v, lw=1.6 if v.role == "uav" else 1.4)
    s = frame.scale
    d_max = run.d_max()
    reads = run.read_times()
    uav = run.uavs[0] if run.uavs else None
    marks: list[Line2D] = []
    for usv in run.usvs:
        t_read = reads.get(usv.name)
        if t_read is None:
            continue
        x, y = usv.at(t_read)
        color = frame.colors[usv.name]
        ax.add_patch(Circle((x / s, y / s), d_max / s, fill=False, ls=":", color=color, lw=1.0))
        ax.plot(x / s, y / s, "o", color=color, ms=9, mec="black", mew=0.8, zorder=5)
        if uav is not None:
            ux, uy = uav.at(t_read)
            ax.plot([x / s, ux / s], [y / s, uy / s], color=color, lw=0.8)
        ax.annotate(f"{usv.name} read\nt = {t_read / ts:.3g} {tu}", (x / s, y / s), textcoords="offset points",
                    xytext=(8, 8), fontsize=7, color=color)
    if reads:
        marks.append(Line2D([], [], marker="o", color="0.5", mec="black", ls="none", ms=8, label="data read"))
    if uav is not None:
        ax.plot(uav.data["x"][0] / s, uav.data["y"][0] / s, marker="*", color="gold", mec="black", ms=16, ls="none",
                zorder=6)
        marks.append(Line2D([], [], marker="*", color="gold", mec="black", ls="none", ms=12, label="mother ship"))
        for e in run.events_named("turned_back"):
            f = e.get("fields", {})
            if "x" in f and "y" in f:
                ax.plot(f["x"] / s, f["y"] / s, marker="X", color="black", ms=9, ls="none", zorder=6)
                marks.append(Line2D([], [], marker="X", color="black", ls="none", label="UAV turned back"))
    frame.setup(ax)
    veh = [Line2D([], [], color=frame.colors[v.name], ls="--" if v.role == "uav" else "-", label=v.name)
           for v in run.vehicles]
    ax.legend(handles=veh + marks + handles + centre + _endpoint_handles(), loc="upper left",
              bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8)
    return fig


def snapshot_times(t_end: float, n: int = 9) -> np.ndarray:
    return np.linspace(0.0, t_end, n)


def snapshots_page(run: RunData, frame: MapFrame, banner: str | None) -> Figure:
    """Small multiples of everyone's position at nine times (the paper's Appendix A)."""
    ts, tu = time_scale(run.t_end)
    fig = new_page("Snapshots of the run (cf. the paper's Appendix A)",
                   "positions at nine evenly spaced times; solid: track so far; faint: the rest of the run"
                   + ("; black line: radio link active" if run.uavs else ""), banner)
    times = snapshot_times(run.t_end)
    windows = run.link_windows()
    gs = fig.add_gridspec(3, 3, left=0.05, right=0.88, top=0.88, bottom=0.06, wspace=0.12, hspace=0.28)
    mappable = None
    for i, t in enumerate(times):
        ax = fig.add_subplot(gs[i // 3, i % 3])
        if frame.field is not None:
            mappable = frame.draw_field(ax, t, n=GRID_SNAPSHOT, alpha=0.85)
            frame.draw_targets(ax, t, n=GRID_SNAPSHOT, lw=1.0)
        frame.draw_centre(ax, upto=t, marker_size=6)
        for v in run.vehicles:
            frame.draw_track(ax, v, upto=t, lw=1.0, ends=False, label=False, faint_rest=True)
            x, y = v.at(t)
            ax.plot(x / frame.scale, y / frame.scale, marker="s" if v.role == "usv" else "^",
                    color=frame.colors[v.name], mec="black", mew=0.5, ms=5, ls="none", zorder=5)
        for uav in run.uavs:
            ux, uy = uav.at(t)
            for usv in run.usvs:
                if any(a <= t <= b for a, b in windows.get(usv.name, [])):
                    x, y = usv.at(t)
                    ax.plot([x / frame.scale, ux / frame.scale], [y / frame.scale, uy / frame.scale], color="black",
                            lw=1.0)
        frame.setup(ax, labels=False)
        ax.set_title(f"({chr(97 + i)}) t = {t / ts:.3g} {tu}", fontsize=9)
        ax.tick_params(labelsize=7)
        if i % 3 == 0:
            ax.set_ylabel(f"y [{frame.unit}]", fontsize=8)
        if i // 3 == 2:
            ax.set_xlabel(f"x [{frame.unit}]", fontsize=8)
    handles = [Line2D([], [], color=frame.colors[v.name], marker="s" if v.role == "usv" else "^",
                      ls="--" if v.role == "uav" else "-", label=v.name) for v in run.vehicles]
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.895, 0.88), fontsize=8)
    if mappable is not None:
        cax = fig.add_axes((0.90, 0.10, 0.012, 0.4))
        fig.colorbar(mappable, cax=cax).set_label("temperature [°C]")
    return fig
