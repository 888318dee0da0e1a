"""The pages of a training report (DDPG / MADDPG): returns and episode lengths with their 50-episode
moving averages (the paper's Figures 12, 13, 16), Q values and losses (Figure 17), the reward per decision
within evaluation episodes (Figure 18's "timing reward"), and the tracking error at the evaluation
episodes in the layout of the paper's Table 3."""
from __future__ import annotations

import json
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .data import TrainingData
from .pages import content_axes, draw_table, new_page, no_data, table_pages, wrap
from .pdf import Page
from .style import binned, envelope, fmt, metric_label, metric_unit, moving_average

WINDOW = 50  # episodes in the moving average, as the paper's Figure 12
EVAL_COLUMNS = 9  # evaluation episodes per block of the Table 3 layout
# The paper's Table 3 rows first (mean and variance of the tracking error), then the mission-2 ones.
EVAL_ORDER = ["cross_track_mean_m", "cross_track_var_m2", "cross_track_rms_m", "cross_track_max_m",
              "within_tolerance_frac", "acquired_frac", "acquire_time_s", "laps", "success_rate", "usvs_read_mean",
              "uav_distance_km_mean", "uav_energy_wh_mean", "uav_energy_left_wh_mean", "mission_time_s_mean",
              "return_mean", "return", "length"]


def training_banner(data: TrainingData) -> str | None:
    return None if data.complete else f"INCOMPLETE: {data.problem or 'the trace could not be read in full'}"


def training_pages(data: TrainingData) -> list[Page]:
    banner = training_banner(data)
    pages = [Page("title", "Training run", lambda: title_page(data)),
             Page("returns", "Returns and episode lengths", lambda: returns_page(data, banner)),
             Page("q-losses", "Q values and losses", lambda: updates_page(data, banner)),
             Page("timing-reward", "Reward per decision", lambda: timing_reward_page(data, banner)),
             Page("evaluation", "Evaluation at checkpoints", lambda: eval_pages(data, banner))]
    if data.config:
        pages.insert(1, Page("config", "Training configuration", lambda: config_pages(data, banner)))
    return pages


def _count(cols: dict[str, dict[str, np.ndarray]], key: str) -> str:
    n = [c[key].size for c in cols.values() if key in c]
    return str(max(n)) if n else "0"


def title_page(data: TrainingData) -> Figure:
    fig = new_page(f"Training report — {data.algo.upper()} {data.preset}".rstrip(),
                   f"scenario {data.scenario_name}" if data.scenario_name else None)
    top = 0.88
    if not data.complete or data.notes:
        lines = ([f"INCOMPLETE: {data.problem}"] if not data.complete else []) + [f"Note: {n}" for n in data.notes]
        text = wrap("\n".join(lines), 150)
        fig.text(0.04, top, text, fontsize=9, va="top", color="white" if not data.complete else "black",
                 fontweight="bold", bbox={"boxstyle": "round,pad=0.5",
                                          "facecolor": "#b30000" if not data.complete else "#fff1cc"})
        top -= 0.03 * (text.count("\n") + 1) + 0.03
    info = data.run_info
    agents = sorted(a for a in data.episodes if a)
    episodes = max((int(np.nanmax(c["episode"])) + 1 for c in data.episodes.values()
                    if "episode" in c and c["episode"].size), default=0)
    rows = [
        ["Trace", data.path.name],
        ["Algorithm", data.algo],
        ["Preset", data.preset or "—"],
        ["Scenario", data.scenario_name or "—"],
        ["Agents", ", ".join(agents) or "one (not named per episode)"],
        ["Episodes", f"{episodes} (messages: {_count(data.episodes, 'time')})"],
        ["Gradient updates logged", _count(data.updates, "time")],
        ["Evaluations", str(data.evals.get("episode", np.zeros(0)).size)],
        ["Run status", info.get("status", "not recorded: training did not finish its trace")
         + (f" — {info['error']}" if info.get("error") else "")],
        ["Wall clock", f"{info.get('wall_start_utc', '?')} to {info.get('wall_end_utc', '?')} "
                       f"({info.get('wall_elapsed_s', '?')} s)" if info else "not recorded"],
        ["Versions", ", ".join(f"{k} {v}" for k, v in data.versions.items()) or "not recorded"],
    ]
    ax = content_axes(fig, top=top, bottom=0.05)
    draw_table(ax, [[k, wrap(v, 120)] for k, v in rows], [0.2, 0.8], fontsize=9, bold_first=True)
    return fig


def _flat_config(config: dict[str, Any], prefix: str = "") -> list[list[str]]:
    rows = []
    for key in config:
        value = config[key]
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            rows.extend(_flat_config(value, name + "."))
        else:
            text = json.dumps(value, sort_keys=True) if isinstance(value, (list, tuple)) else fmt(value, 8)
            rows.append([name, wrap(text, 80)])
    return rows


def config_pages(data: TrainingData, banner: str | None) -> list[Figure]:
    return table_pages("Training configuration", _flat_config(data.config), [0.35, 0.65], header=["setting", "value"],
                       subtitle="hyper-parameters as recorded in the trace (seaair.training)", banner=banner)


def _agent_label(agent: str) -> str:
    return agent or "episode"


def _series(ax: Axes, x: np.ndarray, y: np.ndarray, color: str, label: str, window: int = WINDOW) -> None:
    idx = envelope(y)  # the best and worst episodes stay visible however long the training
    ax.plot(x[idx], y[idx], color=color, lw=0.6, alpha=0.45, label=f"{label}")
    ax.plot(x[idx], moving_average(y, window)[idx], color=color, lw=1.8, label=f"{label}, {window}-episode mean")


def returns_page(data: TrainingData, banner: str | None) -> Figure:
    fig = new_page("Return and steps per episode (cf. the paper's Figures 12, 13 and 16)",
                   f"thin: each episode; thick: trailing {WINDOW}-episode moving average", banner)
    extra = [k for k in ("cross_track_mean_m", "success") if any(k in c for c in data.episodes.values())]
    n = 2 + len(extra)
    gs = fig.add_gridspec(n, 1, left=0.08, right=0.97, top=0.86, bottom=0.07, hspace=0.14)
    axes = [fig.add_subplot(gs[0, 0])]
    axes += [fig.add_subplot(gs[i, 0], sharex=axes[0]) for i in range(1, n)]
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#ff7f0e"]
    for i, (agent, cols) in enumerate(data.episodes.items()):
        c = colors[i % len(colors)]
        ep = cols.get("episode", np.arange(cols["time"].size, dtype=float))
        if "return" in cols:
            _series(axes[0], ep, cols["return"], c, _agent_label(agent))
        if "length" in cols:
            _series(axes[1], ep, cols["length"], c, _agent_label(agent))
        for ax, key in zip(axes[2:], extra):
            if key in cols:
                y = cols[key]
                _series(ax, ep, 100 * y if key == "success" else y, c, _agent_label(agent))
    labels = ["return", "steps per episode"] + [
        "success (moving rate) [%]" if k == "success" else metric_label(k) for k in extra]
    for ax, label in zip(axes, labels):
        ax.set_ylabel(label)
        if ax.lines:
            ax.legend(loc="best", ncol=2, fontsize=7)
        else:
            no_data(ax, f"no {label} in the trace (/train/episode)")
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("episode")
    return fig


def updates_page(data: TrainingData, banner: str | None) -> Figure:
    fig = new_page("Q values and losses per gradient update (cf. the paper's Figure 17)",
                   "line: mean over bins of consecutive updates; band: their min to max", banner)
    gs = fig.add_gridspec(3, 1, left=0.08, right=0.97, top=0.86, bottom=0.07, hspace=0.14)
    axes = [fig.add_subplot(gs[0, 0])]
    axes += [fig.add_subplot(gs[i, 0], sharex=axes[0]) for i in (1, 2)]
    keys = [("q_mean", "mean Q value"), ("critic_loss", "critic loss (TD error²)"), ("actor_loss", "actor loss (−Q)")]
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#ff7f0e"]
    for i, (agent, cols) in enumerate(data.updates.items()):
        c = colors[i % len(colors)]
        step = cols.get("step", np.arange(cols["time"].size, dtype=float))
        for ax, (key, _) in zip(axes, keys):
            if key not in cols:
                continue
            x, mean, lo, hi = binned(step, cols[key])
            ax.fill_between(x, lo, hi, color=c, alpha=0.18, lw=0)
            ax.plot(x, mean, color=c, lw=1.1, label=_agent_label(agent) if agent else key.replace("_", " "))
    for ax, (key, label) in zip(axes, keys):
        ax.set_ylabel(label)
        if not ax.lines:
            no_data(ax, f"no {key} in the trace (/train/update)")
            continue
        ax.legend(loc="best", fontsize=7)
        if key == "critic_loss":
            ys = np.concatenate([ln.get_ydata() for ln in ax.lines])
            if ys.size and np.all(ys[np.isfinite(ys)] > 0):
                ax.set_yscale("log")
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("gradient update (step)")
    return fig


def timing_reward_page(data: TrainingData, banner: str | None) -> Figure:
    """Each decision's reward through the first evaluation episode at a few checkpoints, first to last."""
    fig = new_page("Reward per decision in an evaluation episode (cf. the paper's Figure 18)",
                   "deterministic policy, first evaluation episode at each checkpoint shown; "
                   "thin: each decision, thick: cumulative", banner)
    gs = fig.add_gridspec(2, 1, left=0.08, right=0.97, top=0.86, bottom=0.07, hspace=0.14)
    ax = fig.add_subplot(gs[0, 0])
    cum = fig.add_subplot(gs[1, 0], sharex=ax)
    episodes = sorted(data.eval_rewards)
    if len(episodes) > 5:  # first, last and three between
        episodes = [episodes[round(i * (len(episodes) - 1) / 4)] for i in range(5)]
    colors = ["#c7c7c7", "#9edae5", "#1f77b4", "#ff7f0e", "#d62728"][-len(episodes):] if episodes else []
    for ep, c in zip(episodes, colors):
        period, r = data.eval_rewards[ep]
        t = np.arange(1, r.size + 1) * period / 3600.0
        ax.plot(t, r, color=c, lw=0.9, label=f"after episode {ep + 1}")
        cum.plot(t, np.cumsum(r), color=c, lw=1.6, label=f"after episode {ep + 1}")
    ax.set_ylabel("reward per decision")
    cum.set_ylabel("cumulative reward")
    for a in (ax, cum):
        if a.lines:
            a.legend(loc="best", fontsize=7)
        else:
            no_data(a, "no per-decision rewards in the trace (/train/eval_rewards)")
    ax.tick_params(labelbottom=False)
    cum.set_xlabel("simulated time in the episode [h]")
    return fig


def eval_rows(data: TrainingData) -> tuple[list[int], list[tuple[str, np.ndarray]]]:
    """Evaluation episodes and, per metric, its value at each (the paper's Table 3, transposed as printed)."""
    ev = data.evals
    if "episode" not in ev or not ev["episode"].size:
        return [], []
    episodes = [int(e) for e in ev["episode"]]
    names = [k for k in EVAL_ORDER if k in ev] + sorted(k for k in ev if k not in EVAL_ORDER and k != "episode")
    return episodes, [(k, ev[k]) for k in names]


def eval_pages(data: TrainingData, banner: str | None) -> list[Figure]:
    episodes, metrics = eval_rows(data)
    if not episodes:
        return table_pages("Evaluation at checkpoint episodes", [], [1.0], banner=banner,
                           empty="no evaluations in the trace (/train/eval)")
    figs = []
    fig = new_page("Evaluation at checkpoint episodes (cf. the paper's Table 3)",
                   "deterministic policy evaluated at each checkpoint; columns: training episode", banner)
    ax = content_axes(fig, top=0.86, bottom=0.47)
    used, blocks = 0.0, 0
    for start in range(0, len(episodes), EVAL_COLUMNS):
        cols = episodes[start:start + EVAL_COLUMNS]
        header = ["episode"] + [str(e) for e in cols]
        rows = [[metric_label(k)] + [fmt(v, 4) for v in values[start:start + EVAL_COLUMNS]] for k, values in metrics]
        w = 0.7 / EVAL_COLUMNS
        h = draw_table(ax, rows, [0.3] + [w] * len(cols), header=header, fontsize=8, bold_first=True, top=1.0 - used)
        used += h + 0.05
        blocks += 1
        if used > 0.8 and start + EVAL_COLUMNS < len(episodes):
            break  # the rest is in the plot below and on the continuation pages
    plotted = [(k, v) for k, v in metrics if np.isfinite(v).any()][:4]
    gs = fig.add_gridspec(1, max(len(plotted), 1), left=0.07, right=0.97, top=0.40, bottom=0.08, wspace=0.3)
    x = np.asarray(episodes, dtype=float)
    for i, (k, v) in enumerate(plotted):
        a = fig.add_subplot(gs[0, i])
        a.plot(x, v, "o-", color="#1f77b4", ms=4)
        a.set_xlabel("training episode")
        unit = metric_unit(k)
        a.set_ylabel(f"[{unit}]" if unit and unit != "—" else "")
        a.set_title(metric_label(k, with_unit=False), fontsize=9)
    figs.append(fig)
    shown = blocks * EVAL_COLUMNS
    if shown < len(episodes):  # long evaluation series: the rest of the table on its own pages
        rows = [[str(e)] + [fmt(v[j], 4) for _, v in metrics] for j, e in enumerate(episodes) if j >= shown]
        header = ["episode"] + [metric_label(k) for k, _ in metrics]
        w = 0.88 / max(len(metrics), 1)
        figs += table_pages("Evaluation at checkpoint episodes (continued)", rows, [0.12] + [w] * len(metrics),
                            header=[wrap(h, 18) for h in header], banner=banner)
    return figs
