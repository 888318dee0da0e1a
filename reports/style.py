"""The look every report shares: page size, fixed rcParams, vehicle colours, units and labels, and the
small numeric helpers the figures use (decimation, moving averages, length scaling)."""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from cycler import cycler

PAGE_SIZE = (11.69, 8.27)  # A4 landscape [in]
PNG_DPI = 110
MAX_POINTS = 4000  # per plotted line: more is invisible at page resolution and slows the PDF down
LINE_POINTS = 2400  # per time series: 1200 min/max bins over a page's width, finer than its PNG's pixels
RASTER_POINTS = 2000  # a scatter of more markers than this is drawn as an image inside the vector page

# Fixed so that a report depends on its traces only, never on a user's matplotlibrc, and so that
# output bytes are reproducible (hash salt, embedded fonts; what is rasterized depends on the data only).
RC_PARAMS: dict[str, Any] = {
    "figure.figsize": PAGE_SIZE,
    "figure.dpi": 100,
    "savefig.dpi": PNG_DPI,
    "font.family": "DejaVu Sans",
    "font.size": 9,
    "axes.titlesize": 10,
    # A fixed title height: matplotlib otherwise measures every axes' tick labels to lift its title over
    # them, a tenth of a report's drawing time; no axes here has tick labels on top.
    "axes.titley": 1.0,
    "axes.labelsize": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "legend.fontsize": 8,
    "legend.framealpha": 0.85,
    "lines.linewidth": 1.2,
    "image.cmap": "RdYlBu_r",
    # Type 3 (matplotlib's default) rather than 42: subsetting a TrueType font with fontTools cost about
    # 0.15 s per font face in every report; Type 3 text is still embedded, searchable and copyable.
    "pdf.fonttype": 3,
    "pdf.compression": 6,
    "svg.hashsalt": "seaair-reports",
    "path.simplify": True,
    "axes.prop_cycle": cycler(
        color=["#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f"]),
}

USV_COLORS = ["#8c510a", "#1f78b4", "#33a02c", "#6a3d9a", "#e31a1c", "#ff7f00", "#b15928", "#a6cee3"]
UAV_COLORS = ["#000000", "#525252", "#969696"]
FIELD_CMAP = "RdYlBu_r"
# A fleet's UAVs (and the USVs each read): saturated colours that stay apart over the faded field; no grey,
# which is for the USVs no UAV read. Beyond these, tab20's other colours.
FLEET_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf",
                "#000080", "#808000", "#aec7e8", "#ff9896", "#98df8a", "#c5b0d5", "#ffbb78", "#c49c94"]
UNREAD_COLOR = "#9a9a9a"


def vehicle_color(role: str, index: int) -> str:
    """The paper's Figure 22 palette: brown, blue, green USVs and a black UAV."""
    palette = USV_COLORS if role == "usv" else UAV_COLORS
    return palette[index % len(palette)]


def fleet_color(index: int) -> str:
    """The colour of a fleet's UAV number ``index`` (and of the USVs it read)."""
    return FLEET_COLORS[index % len(FLEET_COLORS)]


def length_scale(values: Sequence[float] | np.ndarray) -> tuple[float, str]:
    """(divisor, unit) for positions: km once the area spans more than 5 km, else m."""
    arr = np.asarray(values, dtype=float)
    arr = arr[np.isfinite(arr)]
    span = float(arr.max() - arr.min()) if arr.size else 0.0
    return (1000.0, "km") if span > 5000.0 else (1.0, "m")


def time_scale(t_end: float) -> tuple[float, str]:
    """(divisor, unit) for time axes: h for runs over 3 h, min over 20 min, else s."""
    if t_end > 3 * 3600:
        return 3600.0, "h"
    if t_end > 1200:
        return 60.0, "min"
    return 1.0, "s"


def decimate(n: int, max_points: int = MAX_POINTS) -> slice | np.ndarray:
    """Indices that keep at most about max_points of n samples, the first and last included."""
    if n <= max_points:
        return slice(None)
    idx = np.unique(np.r_[np.arange(0, n, int(math.ceil(n / max_points))), n - 1])
    return idx


def envelope(y: np.ndarray, max_points: int = LINE_POINTS) -> slice | np.ndarray:
    """Indices of at most ``max_points`` samples of a dense series that draw as the whole series does at
    page resolution: the first and last, and in each of ``max_points // 2 - 1`` equal runs of samples its
    smallest and largest value, in time order. A one-step spike keeps its height (a stride would skip it);
    a run with a NaN keeps one, so a gap stays a gap."""
    y = np.asarray(y, dtype=float)
    n = y.size
    if n <= max_points:
        return slice(None)
    width = -(-n // max(max_points // 2 - 1, 1))  # samples per run, so that at most that many runs
    runs = -(-n // width)
    padded = np.concatenate([y, np.full(runs * width - n, y[-1])]).reshape(runs, width)
    nan = np.isnan(padded)
    lo = np.where(nan, np.inf, padded).argmin(axis=1)
    hi = np.where(nan, -np.inf, padded).argmax(axis=1)
    gap = nan.any(axis=1)
    lo = np.where(gap, nan.argmax(axis=1), lo)  # the run's first NaN instead of its minimum
    base = np.arange(runs) * width
    idx = np.concatenate([[0, n - 1], np.minimum(base + lo, n - 1), np.minimum(base + hi, n - 1)])
    return np.unique(idx)


def binned(x: np.ndarray, y: np.ndarray, bins: int = 1500) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(centre x, mean, min, max) of y in equal-count bins of x: a long noisy series (e.g. a loss per
    gradient step) drawn as its mean with its spread, instead of a million points."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size <= bins:
        return x, y, y, y
    edges = np.linspace(0, x.size, bins + 1).astype(int)
    xs, mean, lo, hi = (np.empty(bins) for _ in range(4))
    for i in range(bins):
        a, b = edges[i], edges[i + 1]
        xs[i] = x[a:b].mean()
        seg = y[a:b]
        mean[i], lo[i], hi[i] = seg.mean(), seg.min(), seg.max()
    return xs, mean, lo, hi


def moving_average(y: np.ndarray, window: int = 50) -> np.ndarray:
    """Trailing mean over up to ``window`` values (shorter at the start), as the paper's Figure 12."""
    y = np.asarray(y, dtype=float)
    if y.size == 0:
        return y
    ok = np.isfinite(y)
    c = np.cumsum(np.where(ok, y, 0.0))
    n = np.cumsum(ok.astype(float))
    c = np.r_[0.0, c]
    n = np.r_[0.0, n]
    idx = np.arange(1, y.size + 1)
    lo = np.maximum(idx - window, 0)
    count = n[idx] - n[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, (c[idx] - c[lo]) / count, np.nan)


def break_wraps(angle_deg: np.ndarray, jump: float = 180.0) -> np.ndarray:
    """An angle in degrees with NaN inserted where it wraps, so a line does not cross the whole axis."""
    a = np.asarray(angle_deg, dtype=float).copy()
    if a.size > 1:
        a[1:][np.abs(np.diff(a)) > jump] = np.nan
    return a


# --- metric names and units -----------------------------------------------------------------------

_SUFFIX_UNITS = [
    ("_m2", "m²"), ("_km", "km"), ("_wh", "Wh"), ("_s", "s"), ("_m", "m"), ("_rad", "rad"), ("_frac", "—"),
    ("_rate", "—"), ("_mps", "m/s"),
]
METRIC_LABELS = {
    "cross_track_mean_m": "cross-track error, mean",
    "cross_track_rms_m": "cross-track error, RMS",
    "cross_track_max_m": "cross-track error, max",
    "cross_track_var_m2": "cross-track error, variance",
    "acquire_time_s": "time to acquire",
    "within_tolerance_frac": "time within tolerance",
    "laps": "laps round the centre",
    "angle_swept_rad": "angle swept",
    "energy_wh": "energy used",
    "usvs_read": "USVs read",
    "usvs_read_mean": "USVs read, mean",
    "success": "success",
    "success_rate": "success rate",
    "uav_distance_km": "UAV distance flown",
    "uav_distance_lower_bound_km": "UAV distance, link-aware lower bound",
    "uav_distance_ratio": "UAV distance / lower bound",
    "uav_energy_wh": "UAV energy used",
    "uav_energy_lower_bound_wh": "UAV energy, link-aware lower bound",
    "uav_energy_ratio": "UAV energy / lower bound",
    "uav_reserve_return": "UAV sent home by the battery reserve",
    "uav_reserve_return_rate": "episodes the battery reserve sent the UAV home",
    "uav_battery_empty_rate": "episodes the UAV's battery emptied",
    "uav_launch_time_s": "UAV take-off",
    "uav_energy_left_wh": "UAV energy left",
    "uav_landed": "UAV landed",
    "uav_battery_empty": "UAV battery empty",
    "mission_time_s": "mission time",
    "read_times_s": "read time",
    "min_distance_m": "closest approach",
    "return": "return",
    "episodes": "evaluation episodes",
    "acquired_frac": "episodes that acquired the isotherm",
    "length": "steps",
    # the fleet mission's (orchestrator/envs/fleet.py)
    "usvs": "USVs",
    "fraction_read": "fraction of USVs read",
    "usvs_read_per_wh": "USVs read per Wh of UAV energy",
    "time_to_read_all_s": "time to read all USVs",
    "uavs_launched": "UAVs launched",
    "uavs_landed": "UAVs landed",
    "uavs_battery_empty": "UAVs whose battery emptied",
    "uavs_reserve_return": "UAVs sent home by the battery reserve",
    "uav_near_misses": "UAV near misses",
    "near_miss_separation_m": "near-miss separation",
    "uav_min_separation_m": "least UAV separation (both airborne)",
    "uav_energy_wh_per_uav": "UAV energy used",
    "uav_distance_km_per_uav": "UAV distance flown",
    "usvs_read_per_uav": "USVs read",
    "uav_launched": "UAV launched",
    "read_by": "read by",
}
# Units the name's suffix does not give (or gives wrongly: "per Wh" is not in Wh)
METRIC_UNITS = {"usvs_read_per_wh": "1/Wh", "uav_energy_wh_per_uav": "Wh", "uav_distance_km_per_uav": "km"}


def metric_unit(name: str) -> str:
    if name.endswith("_mean"):  # an average over evaluation episodes: the unit of what is averaged
        name = name[: -len("_mean")]
    if name in METRIC_UNITS:
        return METRIC_UNITS[name]
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    return ""


def metric_label(name: str, with_unit: bool = True) -> str:
    """A metric's name for people: ``cross_track_mean_m`` -> ``cross-track error, mean [m]``."""
    unit = metric_unit(name)
    if name not in METRIC_LABELS and name.endswith("_mean") and name[: -len("_mean")] in METRIC_LABELS:
        label = METRIC_LABELS[name[: -len("_mean")]] + ", mean"
    elif name in METRIC_LABELS:
        label = METRIC_LABELS[name]
    else:  # the unit suffix says the unit, not the name: energy_left_wh -> "energy left [Wh]"
        suffix = next((s for s, u in _SUFFIX_UNITS if name.endswith(s)), "")
        label = (name[: -len(suffix)] if suffix else name).replace("_", " ")
    return f"{label} [{unit}]" if with_unit and unit and unit != "—" else label


def fmt(value: Any, digits: int = 4) -> str:
    """A value for a table cell: floats to ``digits`` significant figures, NaN/None as a dash."""
    if value is None:
        return "—"
    if isinstance(value, bool) or isinstance(value, np.bool_):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if not math.isfinite(v):
            return "—"
        if 10**digits <= abs(v) < 1e12:  # 21000 s, not 2.1e+04 s
            return f"{v:.0f}"
        return f"{v:.{digits}g}"
    return str(value)
