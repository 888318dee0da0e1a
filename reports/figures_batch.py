"""The pages of a batch report: what was run, completion and success rates per scenario variant, the
distribution of each metric per variant, a per-variant summary, and the failed runs with their errors."""
from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .batch import STATUSES, BatchData, BatchRun, values
from .pages import content_axes, draw_table, new_page, no_data, table_pages, wrap
from .pdf import Page
from .style import fmt, metric_label

STATUS_COLORS = {"ok": "#4daf4a", "failed": "#e41a1c", "timeout": "#ff7f00", "unknown": "#999999"}
METRICS_PER_PAGE = 6
MAX_LABEL = 22  # longer variant labels become V1, V2, ... with a key on the title page


def batch_pages(batch: BatchData) -> list[Page]:
    labels = variant_labels(batch)
    pages = [Page("title", "Batch", lambda: title_pages(batch, labels)),
             Page("rates", "Completion and success rates", lambda: rates_page(batch, labels))]
    axis = batch.numeric_axis()
    if axis is not None and batch.flag_names():
        pages.append(Page("rate-curves", f"Rates against {axis}", lambda: rate_curves_page(batch, axis)))
    metrics = batch.metric_names()
    for k in range(0, len(metrics), METRICS_PER_PAGE):
        chunk = metrics[k:k + METRICS_PER_PAGE]
        pages.append(Page("distributions", "Metric distributions per variant",
                          lambda chunk=chunk: distributions_page(batch, labels, chunk)))
    pages.append(Page("variant-summary", "Summary per variant", lambda: summary_pages(batch, labels)))
    pages.append(Page("failures", "Failed runs", lambda: failures_pages(batch, labels)))
    return pages


def variant_labels(batch: BatchData) -> dict[str, str]:
    """Variant label -> what the plots call it: the grid values ("0.5 / 2") when short, else V1, V2, ..."""
    labels = {}
    for (key, _), (label, _) in zip(batch.groups(), batch.variants()):
        labels[label] = " / ".join(v for _, v in key) or label
    if all(len(n) <= MAX_LABEL for n in labels.values()):
        return labels
    return {n: f"V{i + 1}" for i, n in enumerate(labels)}


def _axis_name(batch: BatchData, labels: dict[str, str]) -> str:
    if any(v.startswith("V") and v[1:].isdigit() for v in labels.values()):
        return "variant (see the title page)"
    return " / ".join(batch.grid_keys) or "variant"


def _counts(runs: list[BatchRun]) -> dict[str, int]:
    out = {s: 0 for s in STATUSES}
    for r in runs:
        out[r.status] = out.get(r.status, 0) + 1
    return out


def title_pages(batch: BatchData, labels: dict[str, str]) -> list[Figure]:
    counts = _counts(batch.runs)
    walls = [r.wall_s for r in batch.runs if r.wall_s is not None]
    seeds = sorted({str(r.seed) for r in batch.runs})
    rows = [
        ["Batch folder", batch.folder.name],
        ["Scenario", batch.scenario],
        ["Runs", f"{len(batch.runs)}: " + ", ".join(f"{n} {s}" for s, n in counts.items())],
        ["Variants", f"{len(labels)} (grid over: {', '.join(batch.grid_keys) or 'nothing but seeds'})"],
        ["Seeds", wrap(", ".join(seeds[:40]) + (" …" if len(seeds) > 40 else ""), 110)],
        ["Wall time", f"{sum(walls):.1f} s in all, {np.mean(walls):.2f} s a run on average" if walls else "—"],
        ["Files", "summary.json" + (", summary.csv" if batch.has_csv else "")
         + (f"; {len(batch.missing_traces)} traces named in the summary are missing" if batch.missing_traces else "")],
    ]
    fig = new_page(f"Batch report — {batch.scenario}", f"{len(batch.runs)} runs in {batch.folder}")
    ax = content_axes(fig, top=0.87, bottom=0.05)
    used = draw_table(ax, rows, [0.17, 0.83], fontsize=9, bold_first=True)
    figs = [fig]
    if any(v.startswith("V") and v[1:].isdigit() for v in labels.values()):
        key_rows = [[short, wrap(label, 110), str(len(runs))] for (label, runs), short
                    in zip(batch.variants(), labels.values())]
        ax.text(0.0, 1.0 - used - 0.04, "Variants", fontsize=10, fontweight="bold", va="top", transform=ax.transAxes)
        if len(key_rows) <= 18:
            draw_table(ax, key_rows, [0.08, 0.8, 0.12], header=["name", "parameters", "runs"], fontsize=8,
                       top=1.0 - used - 0.08)
        else:
            figs += table_pages("Variants", key_rows, [0.08, 0.8, 0.12], header=["name", "parameters", "runs"])
    return figs


def _bar_labels(ax: Axes, labels: list[str]) -> None:
    ax.set_yticks(range(len(labels)), labels)
    ax.invert_yaxis()


def rates_page(batch: BatchData, labels: dict[str, str]) -> Figure:
    fig = new_page("Completion and success rates per variant",
                   "left: runs by status; right: rate of each yes/no metric among finished runs, with the "
                   "number of runs", None)
    variants = batch.variants()
    names = [labels[label] for label, _ in variants]
    flags = batch.flag_names()
    gs = fig.add_gridspec(1, 2, left=0.16, right=0.97, top=0.86, bottom=0.1, wspace=0.35)
    ax = fig.add_subplot(gs[0, 0])
    left = np.zeros(len(variants))
    statuses = list(STATUSES) + sorted({r.status for r in batch.runs} - set(STATUSES))
    for status in statuses:
        n = np.array([sum(r.status == status for r in runs) for _, runs in variants], dtype=float)
        if n.any():
            ax.barh(range(len(variants)), n, left=left, color=STATUS_COLORS.get(status, "#999999"), label=status)
            left += n
    _bar_labels(ax, names)
    ax.set_ylabel(_axis_name(batch, labels))
    ax.set_xlabel("runs")
    ax.set_title("runs by status")
    ax.legend(loc="lower right")
    ax.grid(axis="y", alpha=0)
    ax2 = fig.add_subplot(gs[0, 1])
    if flags:
        height = 0.8 / len(flags)
        for j, flag in enumerate(flags):
            rates, ns = [], []
            for _, runs in variants:
                vals = [r.metrics[flag] for r in runs if isinstance(r.metrics.get(flag), bool)]
                ns.append(len(vals))
                rates.append(100.0 * np.mean(vals) if vals else np.nan)
            y = np.arange(len(variants)) - 0.4 + height * (j + 0.5)
            bars = ax2.barh(y, rates, height=height * 0.9, label=metric_label(flag, with_unit=False))
            for b, rate, n in zip(bars, rates, ns):
                if n:
                    ax2.text(min(rate, 100) + 1, b.get_y() + b.get_height() / 2, f"{rate:.0f}% of {n}", va="center",
                             fontsize=7)
        _bar_labels(ax2, names)
        ax2.set_xlim(0, 118)
        ax2.set_xlabel("rate [%]")
        ax2.legend(loc="lower right", fontsize=7)
        ax2.grid(axis="y", alpha=0)
    else:
        no_data(ax2, "no yes/no metrics (such as success) in the runs' metrics")
    ax2.set_title("mission outcome rates")
    return fig


def rate_curves_page(batch: BatchData, axis: str) -> Figure:
    """Each yes/no metric's rate against the grid's numeric parameter, one line per combination of the other
    grid parameters, with a binomial standard error as a band."""
    fig = new_page(f"Mission outcome rates against {axis}",
                   "rate among finished runs at each value, ± one binomial standard error (shaded); one line per "
                   "combination of the other grid parameters", None)
    flags = batch.flag_names()
    others = [k for k in batch.grid_keys if k != axis]
    gs = fig.add_gridspec(1, len(flags), left=0.08, right=0.97, top=0.84, bottom=0.12, wspace=0.25)
    lines: dict[tuple, dict[float, list[BatchRun]]] = {}
    for run in batch.runs:
        if run.status != "ok":
            continue
        v = dict(run.variant)
        lines.setdefault(tuple(v.get(k) for k in others), {}).setdefault(float(v[axis]), []).append(run)
    for j, flag in enumerate(flags):
        ax = fig.add_subplot(gs[0, j])
        for key, points in lines.items():
            xs, rates, errs = [], [], []
            for x in sorted(points):
                vals = [r.metrics[flag] for r in points[x] if isinstance(r.metrics.get(flag), bool)]
                if vals:
                    p = float(np.mean(vals))
                    xs.append(x)
                    rates.append(100.0 * p)
                    errs.append(100.0 * np.sqrt(p * (1.0 - p) / len(vals)))
            if xs:
                label = ", ".join(f"{k}={v}" for k, v in zip(others, key)) or None
                line, = ax.plot(xs, rates, marker="o", label=label)
                ax.fill_between(xs, np.subtract(rates, errs), np.add(rates, errs), color=line.get_color(), alpha=0.2)
        ax.set_xlabel(axis)
        ax.set_ylabel(f"{metric_label(flag, with_unit=False)} [%]")
        ax.set_ylim(-5, 105)
        if others and len(lines) > 1:
            ax.legend(fontsize=7)
    return fig


def distributions_page(batch: BatchData, labels: dict[str, str], metrics: list[str]) -> Figure:
    fig = new_page("Metric distributions per variant",
                   "box: quartiles and median, whiskers: 1.5 IQR; dots: individual runs (finished runs only)", None)
    variants = batch.variants()
    names = [labels[label] for label, _ in variants]
    cols = 3 if len(metrics) > 2 else len(metrics)
    rows = int(np.ceil(len(metrics) / cols))
    gs = fig.add_gridspec(rows, cols, left=0.07, right=0.98, top=0.86, bottom=0.12, hspace=0.55, wspace=0.3)
    rng = np.random.default_rng(0)  # fixed jitter: the same summary gives the same picture
    for i, metric in enumerate(metrics):
        ax = fig.add_subplot(gs[i // cols, i % cols])
        data = [values(runs, metric) for _, runs in variants]
        present = [k for k, d in enumerate(data) if d.size]
        if present:
            ax.boxplot([data[k] for k in present], positions=present, widths=0.55, showfliers=False,
                       medianprops={"color": "black"}, patch_artist=True,
                       boxprops={"facecolor": "#c6dbef", "edgecolor": "#3182bd"})
            for k in present:
                ax.plot(k + rng.uniform(-0.15, 0.15, data[k].size), data[k], "o", ms=3, color="#08519c", alpha=0.6)
        else:
            no_data(ax, "no finished run has this metric")
        ax.set_xticks(range(len(names)), names, rotation=30 if max(map(len, names)) > 6 else 0, ha="right"
                      if max(map(len, names)) > 6 else "center", fontsize=7)
        ax.set_xlim(-0.6, len(names) - 0.4)
        ax.set_title(metric_label(metric), fontsize=9)
        if i // cols == rows - 1:
            ax.set_xlabel(_axis_name(batch, labels), fontsize=8)
    return fig


def summary_pages(batch: BatchData, labels: dict[str, str]) -> list[Figure]:
    metrics = batch.metric_names()[:5]
    flags = batch.flag_names()[:2]
    header = (["variant", "runs", "ok"] + [wrap(metric_label(f, with_unit=False) + " [%]", 14) for f in flags]
              + [wrap(metric_label(m), 16) for m in metrics])
    rows = []
    for label, runs in batch.variants():
        ok = sum(r.status == "ok" for r in runs)
        cells = [wrap(label, 34), str(len(runs)), str(ok)]
        for f in flags:
            vals = [r.metrics[f] for r in runs if isinstance(r.metrics.get(f), bool)]
            cells.append(f"{100 * np.mean(vals):.0f}" if vals else "—")
        for m in metrics:
            v = values(runs, m)
            cells.append(f"{fmt(v.mean(), 4)} ± {fmt(v.std(ddof=1) if v.size > 1 else 0.0, 3)}" if v.size else "—")
        rows.append(cells)
    rest = 0.66 - 0.07 * len(flags)
    w = rest / max(len(metrics), 1)
    return table_pages("Summary per variant (mean ± standard deviation over finished runs)", rows,
                       [0.24, 0.05, 0.05] + [0.07] * len(flags) + [w] * len(metrics), header=header, fontsize=8)


def failures_pages(batch: BatchData, labels: dict[str, str]) -> list[Figure]:
    label_of = {}
    for label, runs in batch.variants():
        for r in runs:
            label_of[id(r)] = label
    bad = [r for r in batch.runs if r.status != "ok"]
    rows = [[r.id, str(r.seed), wrap(label_of.get(id(r), ""), 30), r.status, wrap(str(r.error or "—"), 66),
             wrap(str(r.trace or "—"), 22)] for r in bad]
    return table_pages(f"Runs that did not finish ({len(bad)} of {len(batch.runs)})", rows,
                       [0.08, 0.05, 0.2, 0.07, 0.43, 0.17],
                       header=["id", "seed", "variant", "status", "error", "trace"], empty="every run finished",
                       fontsize=8)
