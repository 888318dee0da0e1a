"""Plan-view pages of a run: tracks over the temperature field, the rendezvous geometry (the paper's
Figure 22) and a sequence of snapshots (the paper's Appendix A)."""
from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle
from matplotlib.patheffects import withStroke
from matplotlib.ticker import MaxNLocator

from .data import RunData, Vehicle
from .labels import legend_size
from .pages import new_page, no_data
from .style import (
    FIELD_CMAP,
    RASTER_POINTS,
    UNREAD_COLOR,
    decimate,
    fleet_color,
    length_scale,
    time_scale,
    vehicle_color,
)

Extent = tuple[float, float, float, float]  # xmin, xmax, ymin, ymax [m]
GRID_MAP = 260
GRID_SNAPSHOT = 90  # a panel a quarter of the page wide: 30 points an inch
GRID_LEVELS = 60  # coarse: colour levels and the steadiness test need the field's range, not its detail
SNAPSHOT_EVENTS = ("acquired", "launched", "data_read", "turned_back", "landed", "battery_empty")
LEGEND_FONT = 8.0
PAGE_TOP, PAGE_BOTTOM = 0.86, 0.08  # of a map page's panels, in figure fractions


def _bbox(xs: list[np.ndarray], ys: list[np.ndarray], pad_frac: float = 0.06, min_pad: float = 25.0) -> Extent:
    x = np.concatenate(xs) if xs else np.zeros(1)
    y = np.concatenate(ys) if ys else np.zeros(1)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = (x[ok], y[ok]) if ok.any() else (np.zeros(1), np.zeros(1))
    span = max(float(x.max() - x.min()), float(y.max() - y.min()))
    pad = max(pad_frac * span, min_pad)
    return float(x.min()) - pad, float(x.max()) + pad, float(y.min()) - pad, float(y.max()) + pad


def fit_aspect(ext: Extent, aspect: float) -> Extent:
    """Grow the extent (never shrink it) to width / height = aspect, so a map fills its panel."""
    x0, x1, y0, y1 = ext
    w, h = x1 - x0, y1 - y0
    if w / h < aspect:
        grow = (aspect * h - w) / 2
        return x0 - grow, x1 + grow, y0, y1
    grow = (w / aspect - h) / 2
    return x0, x1, y0 - grow, y1 + grow


def slot_aspect(fig: Figure, ax: Axes) -> float:
    pos = ax.get_position()
    return (pos.width * fig.get_figwidth()) / (pos.height * fig.get_figheight())


def fleet_colors(run: RunData) -> dict[str, str]:
    """A fleet's colours: each UAV its own, each USV that of the UAV that read it, grey for one none read."""
    uavs = {v.name: fleet_color(i) for i, v in enumerate(run.uavs)}
    by = run.read_by()
    out = {v.name: uavs.get(by.get(v.name, ""), UNREAD_COLOR) for v in run.usvs}
    out.update(uavs)
    return out


class MapFrame:
    """The shared geometry of a run's maps: extents [m], display unit, colours and field levels."""

    def __init__(self, run: RunData):
        self.run = run
        xs = [v.data["x"] for v in run.vehicles]
        ys = [v.data["y"] for v in run.vehicles]
        if run.eddy is not None and "centre_x" in run.eddy.data:
            xs.append(run.eddy.data["centre_x"])
            ys.append(run.eddy.data["centre_y"])
        self.bbox = _bbox(xs, ys)
        self.scale, self.unit = length_scale(np.r_[self.bbox])
        self.colors = {v.name: vehicle_color(v.role, i) for i, v in enumerate(run.usvs)}
        self.colors.update({v.name: vehicle_color(v.role, i) for i, v in enumerate(run.uavs)})
        if run.is_fleet:  # by UAV: a UAV's own colour, a USV the colour of the UAV that read it (grey: none)
            self.colors = fleet_colors(run)
        self.zoom = self._zoom_bbox()
        self.field = run.eddy.field if run.eddy is not None else None
        self._grids: dict[tuple[Extent, float, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _zoom_bbox(self) -> Extent | None:
        """Around the USVs (and where they were read) when that is much smaller than the whole map, as
        when a UAV flies 100 km out from a group of USVs a few km apart."""
        if not self.run.usvs or not self.run.uavs:
            return None
        xs = [u.data["x"] for u in self.run.usvs]
        ys = [u.data["y"] for u in self.run.usvs]
        uav = self.run.uavs[0]
        xs.append(uav.data["x"][:1])
        ys.append(uav.data["y"][:1])
        box = _bbox(xs, ys, pad_frac=0.04, min_pad=0.6 * self.run.d_max())
        full = (self.bbox[1] - self.bbox[0]) * (self.bbox[3] - self.bbox[2])
        area = (box[1] - box[0]) * (box[3] - box[2])
        return box if area < 0.3 * full else None

    def levels(self, boxes: list[Extent], times: list[float]) -> np.ndarray | None:
        """Colour levels shared by a page's panels: the 1st to 99th percentile of the field they show (a
        linear cone keeps falling far from the eddy; the water round the vehicles should set the scale)."""
        if self.field is None:
            return None
        temps = np.concatenate([self.grid(b, t, GRID_LEVELS)[2].ravel() for b in boxes for t in times])
        lo, hi = np.nanpercentile(temps, [1, 99])
        for usv in self.run.usvs:  # keep every target isotherm inside the colour scale
            if usv.target_T is not None:
                lo, hi = min(lo, usv.target_T), max(hi, usv.target_T)
        if not hi > lo:
            hi = lo + 1.0
        return MaxNLocator(nbins=16).tick_values(lo, hi)

    def grid(self, ext: Extent, t: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        key = (ext, float(t), n)
        if key not in self._grids:
            assert self.field is not None
            self._grids[key] = self.field.grid(ext, t, n)
        return self._grids[key]

    @property
    def centre_moves(self) -> bool:
        """Whether the eddy's centre, as its FMU reported it, moved during the run."""
        eddy = self.run.eddy
        if eddy is None or "centre_x" not in eddy.data or "centre_y" not in eddy.data:
            return False
        return bool(np.ptp(eddy.data["centre_x"]) > 0 or np.ptp(eddy.data["centre_y"]) > 0)

    @property
    def steady(self) -> bool:
        """True when the field at the end looks like the field at the start: the centre the FMU reported
        moved less than 3 % of the map, and the field on the map changed by less than 2 % of its range
        (isotherms that wiggle change it without moving the centre; 2 % is what the shipped drifting
        eddy's wiggle turning by half a radian changes)."""
        if self.field is None:
            return True
        span = max(self.bbox[1] - self.bbox[0], self.bbox[3] - self.bbox[2])
        eddy = self.run.eddy
        if eddy is not None and "centre_x" in eddy.data and "centre_y" in eddy.data and eddy.data["time"].size:
            cx, cy = eddy.data["centre_x"], eddy.data["centre_y"]
            if np.nanmax(np.hypot(cx - cx[0], cy - cy[0])) >= 0.03 * span:
                return False
        start = self.grid(self.bbox, 0.0, GRID_LEVELS)[2]
        end = self.grid(self.bbox, self.run.t_end, GRID_LEVELS)[2]
        lo, hi = np.nanpercentile(start, [1, 99])
        if not hi > lo:  # a uniform field
            return bool(np.nanmax(np.abs(end - start)) == 0)
        return bool(np.nanpercentile(np.abs(end - start), 99) < 0.02 * (hi - lo))

    def usv_zooms(self) -> list[tuple[Vehicle, Extent]]:
        """A box round each USV's track when the tracks are small on the whole map (mission 1 on a
        50 km eddy: kilometres of track, metres of cross-track error), else none."""
        if self.run.uavs or not self.run.usvs or len(self.run.usvs) > 4:
            return []
        span = max(self.bbox[1] - self.bbox[0], self.bbox[3] - self.bbox[2])
        out = []
        for usv in self.run.usvs:
            box = _bbox([usv.data["x"]], [usv.data["y"]], pad_frac=0.12, min_pad=0.01 * span)
            if max(box[1] - box[0], box[3] - box[2]) > 0.35 * span:
                return []
            out.append((usv, box))
        return out

    def setup(self, ax: Axes, ext: Extent, labels: bool = True) -> None:
        s = self.scale
        ax.set_xlim(ext[0] / s, ext[1] / s)
        ax.set_ylim(ext[2] / s, ext[3] / s)
        ax.set_aspect("equal", adjustable="box")
        if labels:
            ax.set_xlabel(f"x (east) [{self.unit}]")
            ax.set_ylabel(f"y (north) [{self.unit}]")

    def draw_field(self, ax: Axes, ext: Extent, t: float, levels: np.ndarray | None, n: int = GRID_MAP,
                   alpha: float = 1.0):
        """Filled temperature contours at time t; returns the mappable for a colour bar (or None)."""
        if self.field is None or levels is None:
            return None
        gx, gy, temp = self.grid(ext, t, n)
        s = self.scale
        return ax.contourf(gx / s, gy / s, temp, levels=levels, cmap=FIELD_CMAP, alpha=alpha, extend="both")

    def draw_targets(self, ax: Axes, ext: Extent, t: float, n: int = GRID_MAP, lw: float = 1.6) -> list[Line2D]:
        """Each USV's target isotherm at time t, dashed (in its colour when there are several)."""
        handles: list[Line2D] = []
        if self.field is None:
            return handles
        gx, gy, temp = self.grid(ext, t, n)
        s = self.scale
        lo, hi = float(np.nanmin(temp)), float(np.nanmax(temp))
        several = len({u.target_T for u in self.run.usvs if u.target_T is not None}) > 1
        colors: dict[float, str] = {}  # target -> colour; a target two USVs share: the later one's, on top
        for usv in self.run.usvs:
            target = usv.target_T
            if target is None or not lo < target < hi or (not several and target in colors):
                continue
            colors[target] = self.colors[usv.name] if several else "black"
            handles.append(Line2D([], [], color=colors[target], ls="--", lw=lw, label=target_label(usv, several)))
        if colors:
            targets = sorted(colors)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                # one contour call for all the targets: each call sets up the contour generator anew
                ax.contour(gx / s, gy / s, temp, levels=targets, colors=[colors[k] for k in targets], linestyles="--",
                           linewidths=lw)
        return handles

    def legend_labels(self, *extra: str) -> list[str]:
        """Every label a map page's legend may show (vehicles, targets, centre, ends) and ``extra``."""
        several = len({u.target_T for u in self.run.usvs if u.target_T is not None}) > 1
        targets = [target_label(u, several) for u in self.run.usvs if u.target_T is not None and self.field is not None]
        ends = [str(h.get_label()) for h in endpoint_handles(bool(self.run.uavs))]
        return [v.name for v in self.run.vehicles] + targets + ["eddy centre and its path", *extra, *ends]

    def draw_centre(self, ax: Axes, upto: float | None = None, marker_size: float = 9) -> list[Line2D]:
        eddy = self.run.eddy
        if eddy is None or "centre_x" not in eddy.data or not eddy.data["time"].size:
            return []
        t = eddy.data["time"]
        k = t.size if upto is None else max(1, int(np.searchsorted(t, upto, side="right")))
        cx, cy = eddy.data["centre_x"][:k] / self.scale, eddy.data["centre_y"][:k] / self.scale
        idx = decimate(cx.size, 1000)
        moved = self.centre_moves
        if moved:
            ax.plot(cx[idx], cy[idx], color="0.15", lw=1.2, ls="-.")
        ax.plot(cx[-1], cy[-1], marker="+", color="0.1", ms=marker_size, mew=2, ls="none")
        return [Line2D([], [], color="0.15", ls="-." if moved else "none", marker="+", mew=2,
                       label="eddy centre" + (" and its path" if moved else ""))]

    def draw_track(self, ax: Axes, v: Vehicle, upto: float | None = None, lw: float = 1.4, ends: bool = True,
                   faint_rest: bool = False) -> None:
        t = v.t
        k = t.size if upto is None else max(1, int(np.searchsorted(t, upto, side="right")))
        x, y = v.data["x"] / self.scale, v.data["y"] / self.scale
        color = self.colors[v.name]
        ls = "--" if v.role == "uav" else "-"
        if faint_rest and k < t.size:
            idx = decimate(t.size, 1500)
            ax.plot(x[idx], y[idx], color=color, lw=0.7, alpha=0.3, ls=ls)
        idx = decimate(k, 3000)
        ax.plot(x[:k][idx], y[:k][idx], color=color, lw=lw, ls=ls)
        if ends:
            ax.plot(x[0], y[0], marker="o", mfc="white", mec=color, mew=1.5, ms=6, ls="none", zorder=4)
            ax.plot(x[k - 1], y[k - 1], marker="s" if v.role == "usv" else "^", color=color, ms=6, ls="none",
                    mec="white", mew=0.6, zorder=4)

    def draw_probe_points(self, ax: Axes):
        """For an eddy we cannot reconstruct: the temperature each vehicle measured, as coloured points."""
        eddy = self.run.eddy
        if eddy is None:
            return None
        xs, ys, temps = [], [], []
        for v in self.run.vehicles:
            col = None
            if v.probe:
                col = eddy.data.get(f"{v.probe}.T", eddy.data.get(f"{v.probe}.T_true"))
            if col is None:
                continue
            n = min(col.size, v.t.size)
            idx = decimate(n, 1500)
            xs.append(v.data["x"][:n][idx])
            ys.append(v.data["y"][:n][idx])
            temps.append(col[:n][idx])
        if not xs:
            return None
        n = sum(x.size for x in xs)
        return ax.scatter(np.concatenate(xs) / self.scale, np.concatenate(ys) / self.scale, c=np.concatenate(temps),
                          cmap=FIELD_CMAP, s=7, zorder=3, linewidths=0, rasterized=n > RASTER_POINTS)

    def vehicle_handles(self) -> list[Line2D]:
        return [Line2D([], [], color=self.colors[v.name], ls="--" if v.role == "uav" else "-", label=v.name)
                for v in self.run.vehicles]



def lazy_frame(run: RunData) -> Callable[[], MapFrame]:
    """The run's map frame, built on first use inside a page, so that odd data costs one page at most."""
    frames: list[MapFrame] = []

    def frame() -> MapFrame:
        if not frames:
            frames.append(MapFrame(run))
        return frames[0]

    return frame

def target_label(usv: Vehicle, several: bool) -> str:
    return f"target isotherm {usv.target_T:.2f} °C" + (f" ({usv.name})" if several else "")


@dataclass(frozen=True)
class SideColumn:
    """The right-hand column of a map page, sized to its legend: the legend on top, the colour bar
    under it, so that a legend of many entries neither squeezes the maps nor hides them."""

    x: float  # where it starts [figure fraction]
    legend_height: float  # [figure fraction]

    @classmethod
    def for_labels(cls, fig: Figure, labels: Sequence[str]) -> SideColumn:
        width, height = legend_size(labels, LEGEND_FONT)
        return cls(0.985 - width / (fig.get_figwidth() * 72.0), height / (fig.get_figheight() * 72.0))

    @property
    def maps_right(self) -> float:
        return self.x - 0.035

    def legend(self, fig: Figure, handles: list[Line2D]) -> None:
        fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(self.x, PAGE_TOP), fontsize=LEGEND_FONT,
                   borderaxespad=0.0)

    def colorbar(self, fig: Figure, mappable: ScalarMappable, label: str) -> None:
        top = PAGE_TOP - self.legend_height - 0.08
        bottom = PAGE_BOTTOM + 0.04
        cax = fig.add_axes((self.x + 0.01, bottom, 0.013, max(top - bottom, 0.12)))
        fig.colorbar(mappable, cax=cax).set_label(label)


def endpoint_handles(uav: bool) -> list[Line2D]:
    out = [Line2D([], [], marker="o", mfc="white", mec="0.3", ls="none", label="start"),
           Line2D([], [], marker="s", color="0.3", ls="none", label="end (USV)")]
    if uav:
        out.append(Line2D([], [], marker="^", color="0.3", ls="none", label="end (UAV)"))
    return out


def _zoom_box(ax: Axes, frame: MapFrame, ext: Extent) -> None:
    s = frame.scale
    ax.add_patch(Rectangle((ext[0] / s, ext[2] / s), (ext[1] - ext[0]) / s, (ext[3] - ext[2]) / s, fill=False,
                           ec="black", lw=0.9, ls=":", zorder=6))


def map_page(run: RunData, frame: MapFrame, banner: str | None) -> Figure:
    """Trajectories over the temperature field: at start and end when the eddy moves, else the steady
    field with a zoom on the USVs when the whole map is much larger."""
    ts, tu = time_scale(run.t_end)
    subtitle = run.eddy.field_note if run.eddy is not None else "no eddy component in this run"
    fig = new_page("Trajectories over the temperature field", subtitle, banner)
    moving = frame.field is not None and not frame.steady
    panels: list[tuple[float, Extent | None, str]]  # (field time, extent or None for the whole map, title)
    # A zoom shows a track against its isotherm, so none without a field (the measured points suffice).
    zooms = [] if moving or frame.field is None else frame.usv_zooms()
    if moving:
        panels = [(0.0, None, "field at t = 0"), (run.t_end, None, f"field at the end, t = {run.t_end / ts:.4g} {tu}")]
    elif frame.zoom is not None:
        panels = [(run.t_end, None, "whole run"), (run.t_end, frame.zoom, "zoom on the USVs")]
    else:
        panels = [(run.t_end, None, ("field at the end" if frame.centre_moves else "steady field")
                   if frame.field is not None else "temperature measured along the tracks")]
    if zooms:
        return _map_with_zooms(run, frame, fig, panels[0], zooms)
    side = SideColumn.for_labels(fig, frame.legend_labels())
    gs = fig.add_gridspec(1, len(panels), left=0.07, right=side.maps_right, top=PAGE_TOP, bottom=PAGE_BOTTOM,
                          wspace=0.22)
    axes = [fig.add_subplot(gs[0, i]) for i in range(len(panels))]
    boxes = [fit_aspect(ext if ext is not None else frame.bbox, slot_aspect(fig, ax))
             for ax, (_, ext, _) in zip(axes, panels)]
    levels = frame.levels(boxes, [t for t, _, _ in panels])
    mappable = None
    handles: list[Line2D] = []
    centre: list[Line2D] = []
    for ax, box, (t, ext, title) in zip(axes, boxes, panels):
        if frame.field is not None:
            mappable = frame.draw_field(ax, box, t, levels)
            handles = frame.draw_targets(ax, box, t)
        else:
            mappable = frame.draw_probe_points(ax)
        centre = frame.draw_centre(ax, upto=t)
        for v in run.vehicles:
            frame.draw_track(ax, v, lw=1.4 if frame.field is not None else 0.8)
        if ext is None and len(panels) == 2 and not moving:
            _zoom_box(ax, frame, boxes[1])
        frame.setup(ax, box)
        ax.set_title(title)
        ax.grid(alpha=0.25)
    side.legend(fig, frame.vehicle_handles() + handles + centre + endpoint_handles(bool(run.uavs)))
    if mappable is not None:
        side.colorbar(fig, mappable, "temperature [°C]" if frame.field is not None else "measured temperature [°C]")
    if not run.vehicles:
        no_data(axes[0], "no vehicle positions in this trace")
    return fig


def _map_with_zooms(run: RunData, frame: MapFrame, fig: Figure, whole: tuple[float, Extent | None, str],
                    zooms: list[tuple[Vehicle, Extent]]) -> Figure:
    """The whole map on the left, one zoom per USV on the right (its track against its isotherm)."""
    t, _, title = whole
    n = len(zooms)
    rows, cols = (n, 1) if n <= 3 else (2, 2)
    side = SideColumn.for_labels(fig, frame.legend_labels())
    outer = fig.add_gridspec(1, 2, left=0.06, right=side.maps_right, top=PAGE_TOP, bottom=PAGE_BOTTOM, wspace=0.18,
                             width_ratios=[1.25, 1])
    ax = fig.add_subplot(outer[0, 0])
    inner = outer[0, 1].subgridspec(rows, cols, hspace=0.35, wspace=0.3)
    zaxes = [fig.add_subplot(inner[i // cols, i % cols]) for i in range(n)]
    box = fit_aspect(frame.bbox, slot_aspect(fig, ax))
    zboxes = [fit_aspect(z, slot_aspect(fig, a)) for (_, z), a in zip(zooms, zaxes)]
    levels = frame.levels([box], [t])
    mappable = frame.draw_field(ax, box, t, levels)
    handles = frame.draw_targets(ax, box, t)
    centre = frame.draw_centre(ax, upto=t)
    for v in run.vehicles:
        frame.draw_track(ax, v)
    for zbox in zboxes:
        _zoom_box(ax, frame, zbox)
    frame.setup(ax, box)
    ax.set_title(title)
    for (usv, _), zax, zbox in zip(zooms, zaxes, zboxes):
        frame.draw_field(zax, zbox, t, levels, n=160)
        frame.draw_targets(zax, zbox, t, n=160, lw=1.3)
        for v in run.usvs:
            frame.draw_track(zax, v, lw=1.2)
        frame.setup(zax, zbox, labels=False)
        zax.set_title(f"zoom on {usv.name}", fontsize=9)
        zax.tick_params(labelsize=7)
    side.legend(fig, frame.vehicle_handles() + handles + centre + endpoint_handles(False))
    if mappable is not None:
        side.colorbar(fig, mappable, "temperature [°C]")
    return fig


def geometry_page(run: RunData, frame: MapFrame, banner: str | None) -> Figure:
    """Mission 2: the UAV's round trip and the USVs' paths, with where each USV was read (paper Fig. 22)."""
    ts, tu = time_scale(run.t_end)
    fig = new_page("UAV and USV paths with the read positions (cf. the paper's Figure 22)",
                   "big dots: USV when all its data had been read; dotted circle: radio range d_max around it; "
                   "thin line: to the UAV at that moment", banner)
    exts: list[Extent | None] = [None] + ([frame.zoom] if frame.zoom is not None else [])
    side = SideColumn.for_labels(fig, frame.legend_labels("data read", "mother ship", "UAV turned back"))
    gs = fig.add_gridspec(1, len(exts), left=0.07, right=side.maps_right, top=PAGE_TOP, bottom=PAGE_BOTTOM, wspace=0.22,
                          width_ratios=[1.0] + ([1.6] if len(exts) == 2 else []))
    s = frame.scale
    d_max = run.d_max()
    reads = run.read_times()
    uav = run.uavs[0] if run.uavs else None
    axes = [fig.add_subplot(gs[0, i]) for i in range(len(exts))]
    boxes = [fit_aspect(ext if ext is not None else frame.bbox, slot_aspect(fig, ax)) for ax, ext in zip(axes, exts)]
    handles: list[Line2D] = []
    centre: list[Line2D] = []
    marks: list[Line2D] = []
    for ax, box, ext in zip(axes, boxes, exts):
        handles = frame.draw_targets(ax, box, run.t_end, lw=0.9) if frame.field is not None else []
        centre = frame.draw_centre(ax)
        for v in run.vehicles:
            frame.draw_track(ax, v, lw=1.6 if v.role == "uav" else 1.4)
        marks = []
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
                ax.plot([x / s, ux / s], [y / s, uy / s], color=color, lw=0.9)
            if ext is not None or len(exts) == 1:
                ax.annotate(f"{usv.name} read at {t_read / ts:.4g} {tu}", (x / s, y / s), textcoords="offset points",
                            xytext=(9, -12), fontsize=7.5, color=color, fontweight="bold", zorder=7,
                            path_effects=[withStroke(linewidth=2.5, foreground="white")])
        if reads:
            marks.append(Line2D([], [], marker="o", color="0.6", mec="black", ls="none", ms=8, label="data read"))
        if uav is not None:
            ax.plot(uav.data["x"][0] / s, uav.data["y"][0] / s, marker="*", color="gold", mec="black", ms=15,
                    ls="none", zorder=6)
            marks.append(Line2D([], [], marker="*", color="gold", mec="black", ls="none", ms=12, label="mother ship"))
            for e in run.events_named("turned_back"):
                f = e.get("fields", {})
                if "x" in f and "y" in f:
                    ax.plot(f["x"] / s, f["y"] / s, marker="X", color="black", ms=9, ls="none", zorder=6)
                    marks.append(Line2D([], [], marker="X", color="black", ls="none", label="UAV turned back"))
        if ext is None and len(exts) == 2:
            _zoom_box(ax, frame, boxes[1])
        frame.setup(ax, box)
        ax.set_title("whole round trip" if ext is None else "zoom on the USVs")
    side.legend(fig, frame.vehicle_handles() + marks + handles + centre + endpoint_handles(bool(uav)))
    return fig


def snapshot_times(run: RunData, n: int = 9) -> list[tuple[float, str]]:
    """n times to show: start and end, the run's key events (acquisition, launch, each read, turn back,
    landing), and evenly spread times filling the largest gaps. Each with the event it shows, if any."""
    t_end = max(run.t_end, 0.0)
    chosen: dict[float, str] = {0.0: "start", t_end: "end"}
    close = 0.01 * t_end
    for e in run.events:
        if e.get("name") not in SNAPSHOT_EVENTS or len(chosen) >= n:
            continue
        t = float(e.get("time", 0.0))
        if all(abs(t - c) > close for c in chosen):
            agent = e.get("fields", {}).get("agent", "")
            chosen[t] = f"{agent} {e['name'].replace('_', ' ')}".strip()
    while len(chosen) < n and t_end > 0:
        times = sorted(chosen)
        gaps = np.diff(times)
        k = int(np.argmax(gaps))
        chosen[float(times[k] + gaps[k] / 2)] = ""
    return sorted(chosen.items())[:n]


def snapshots_page(run: RunData, frame: MapFrame, banner: str | None) -> Figure:
    """Small multiples of everyone's position at nine times (the paper's Appendix A)."""
    ts, tu = time_scale(run.t_end)
    fig = new_page("Snapshots of the run (cf. the paper's Appendix A)",
                   "positions at nine times: start, key events, end and evenly between; solid: track so far, faint: "
                   "the rest" + ("; black line: radio link active" if run.uavs else ""), banner)
    windows = run.link_windows()
    gs = fig.add_gridspec(3, 3, left=0.05, right=0.86, top=0.88, bottom=0.06, wspace=0.14, hspace=0.3)
    mappable = None
    snaps = snapshot_times(run)
    axes = [fig.add_subplot(gs[i // 3, i % 3]) for i in range(len(snaps))]
    box = fit_aspect(frame.bbox, slot_aspect(fig, axes[0]))
    levels = frame.levels([box], [t for t, _ in snaps])
    for i, ((t, what), ax) in enumerate(zip(snaps, axes)):
        if frame.field is not None:
            mappable = frame.draw_field(ax, box, t, levels, n=GRID_SNAPSHOT, alpha=0.85)
            frame.draw_targets(ax, box, t, n=GRID_SNAPSHOT, lw=1.0)
        frame.draw_centre(ax, upto=t, marker_size=6)
        for v in run.vehicles:
            frame.draw_track(ax, v, upto=t, lw=1.0, ends=False, faint_rest=True)
            x, y = v.at(t)
            ax.plot(x / frame.scale, y / frame.scale, marker="s" if v.role == "usv" else "^",
                    color=frame.colors[v.name], mec="black", mew=0.5, ms=5, ls="none", zorder=5)
        for uav in run.uavs:
            ux, uy = uav.at(t)
            for usv in run.usvs:
                if any(a <= t <= b for a, b in windows.get(usv.name, [])):
                    x, y = usv.at(t)
                    ax.plot([x / frame.scale, ux / frame.scale], [y / frame.scale, uy / frame.scale], color="black",
                            lw=1.2, zorder=6)
        frame.setup(ax, box, labels=False)
        ax.set_title(f"({chr(97 + i)}) t = {t / ts:.4g} {tu}" + (f": {what}" if what else ""), fontsize=8.5)
        # every panel shows the same box: its numbers once per row and column, on the outer panels
        left, bottom = i % 3 == 0, i + 3 >= len(snaps)
        ax.tick_params(labelsize=7, labelleft=left, labelbottom=bottom)
        for axis in (ax.xaxis, ax.yaxis):  # a small panel: four intervals are enough (each tick costs ms)
            axis.set_major_locator(MaxNLocator(nbins=4))
        if left:
            ax.set_ylabel(f"y [{frame.unit}]", fontsize=8)
        if bottom:
            ax.set_xlabel(f"x [{frame.unit}]", fontsize=8)
    handles = [Line2D([], [], color=frame.colors[v.name], marker="s" if v.role == "usv" else "^",
                      ls="--" if v.role == "uav" else "-", label=v.name) for v in run.vehicles]
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.875, 0.88), fontsize=8)
    if mappable is not None:
        cax = fig.add_axes((0.885, 0.10, 0.013, 0.45))
        fig.colorbar(mappable, cax=cax).set_label("temperature [°C]")
    return fig
