"""PDF reports from traces: runs of both missions, a training trace, a batch folder, a folder of traces,
reproducible bytes, and traces that are cut short, damaged or not traces at all."""
from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from seaair import cli
from seaair.orchestrator.trace import TraceWriter, read_trace
from seaair.reports import ReportError, make_report
from seaair.reports.data import load_run
from seaair.reports.figures_run import title_page
from seaair.reports.style import moving_average


def pdf_pages(path: Path) -> int:
    """Page count: with pypdf when it is installed, else the PDF's page objects (matplotlib writes no
    object streams, so every page is a plain '/Type /Page' object)."""
    try:
        from pypdf import PdfReader
    except ImportError:
        return len(re.findall(rb"/Type\s*/Page\b", path.read_bytes()))
    return len(PdfReader(str(path)).pages)


def _mission_trace(path: Path, scenario: str, sets: dict) -> Path:
    from seaair.agents.policy import load_policy
    from seaair.orchestrator.envs import make
    from seaair.orchestrator.runner import run_mission
    from seaair.orchestrator.scenario import load_scenario

    env = make(load_scenario(scenario, sets))
    result = run_mission(env, load_policy("contour", env), path)
    assert result.status == "ok", result.error
    return path


@pytest.fixture(scope="module")
def traces(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("traces")
    return {
        "m1": _mission_trace(folder / "m1.mcap", "isotherm-paper", {"duration": 90.0}),
        # Coarser steps keep it quick; long enough for the UAV to launch (3 h) and read two USVs.
        "m2": _mission_trace(folder / "m2.mcap", "rendezvous-paper",
                             {"duration": 11700.0, "step_size": 5.0, "mission.sample_rate": 0.2}),
    }


def training_trace(path: Path, episodes: int = 120) -> Path:
    """A small synthetic training trace with exactly the topics and fields the training writes."""
    rng = np.random.default_rng(0)
    config = {"episodes": episodes, "lr_actor": 1e-3, "lr_critic": 1e-4, "gamma": 0.99, "tau": 0.01}
    meta = {"seaair.training": {"algo": "ddpg", "preset": "paper", "config": json.dumps(config)}}
    with TraceWriter(path, metadata=meta) as trace:
        for topic in ("/train/episode", "/train/update", "/train/eval", "/train/eval_rewards"):
            trace.add_channel(topic, "seaair." + topic.split("/")[-1], {"type": "object"})
        step = 0
        for ep in range(episodes):
            trace.write("/train/episode", ep, {"episode": ep, "return": float(-10 + ep / 10 + rng.normal()),
                                               "length": 100 + ep % 7, "cross_track_mean_m": float(20 / (1 + ep))})
            for _ in range(5):
                step += 1
                trace.write("/train/update", ep, {"step": step, "episode": ep, "critic_loss": float(1 / step),
                                                  "actor_loss": float(-step / 600), "q_mean": float(step / 600)})
            if ep % 20 == 19:
                trace.write("/train/eval", ep, {"episode": ep, "cross_track_mean_m": 2.0 / (1 + ep / 100),
                                                "cross_track_var_m2": 0.009 / (1 + ep / 100), "laps": 1.0})
                trace.write("/train/eval_rewards", ep, {"episode": ep, "control_period_s": 1.0,
                                                        "reward": [float(-1 / (1 + k + ep)) for k in range(50)]})
    return path


def batch_folder(folder: Path) -> Path:
    (folder / "runs").mkdir(parents=True)
    runs = []
    for i, (noise, seed) in enumerate((n, s) for n in (0.0, 0.5) for s in range(3)):
        failed = i == 4
        runs.append({"id": f"run-{i:03d}", "seed": seed, "params": {"eddy.noise_std": noise, "seed": seed},
                     "status": "failed" if failed else "ok",
                     "error": "FmuError: usv_0 fmi2DoStep returned fmi2Error at t = 12 s" if failed else None,
                     "trace": f"runs/run-{i:03d}.mcap", "wall_s": 1.0 + i,
                     "metrics": {} if failed else {"cross_track_mean_m": 2.0 + 4 * noise + 0.1 * seed,
                                                   "laps": 1.0 + 0.1 * seed, "success": seed != 2}})
    (folder / "summary.json").write_text(json.dumps({"scenario": "isotherm-paper", "runs": runs}))
    (folder / "summary.csv").write_text("id,status\n")
    return folder


def _check(result, pdf: Path, figures: Path | None = None) -> None:
    assert pdf.exists() and pdf.read_bytes().startswith(b"%PDF")
    assert pdf_pages(pdf) == result.pages == len(result.page_titles)
    assert not result.warnings, result.warnings
    if figures is not None:
        assert len(result.figures) == result.pages
        assert all(p.exists() and p.read_bytes().startswith(b"\x89PNG") for p in result.figures)


def test_mission1_report(traces: dict[str, Path], tmp_path: Path) -> None:
    pdf, figs = tmp_path / "m1.pdf", tmp_path / "figs"
    result = make_report(traces["m1"], pdf, figures_dir=figs)
    _check(result, pdf, figs)
    assert result.kind == "run" and result.complete
    for title in ("Trajectories over the temperature field", "Cross-track distance", "Measured and true temperature",
                  "Heading and speed", "Episode metrics", "Event log", "Snapshots"):
        assert title in result.page_titles
    assert "UAV flight and energy" not in result.page_titles
    run = load_run(read_trace(traces["m1"]))
    assert run.eddy is not None and run.eddy.field is not None  # our Eddy: field reconstructed and checked
    assert run.usvs[0].target_T == 10.0


def test_mission2_report(traces: dict[str, Path], tmp_path: Path) -> None:
    pdf = tmp_path / "m2.pdf"
    result = make_report(traces["m2"], pdf)
    _check(result, pdf)
    for title in ("UAV and USV paths", "Distances and radio links", "UAV flight and energy", "Snapshots"):
        assert title in result.page_titles
    run = load_run(read_trace(traces["m2"]))
    assert run.events_named("launched")  # the UAV flew, so its pages show a flight
    assert len(run.read_times()) == run.metrics["all"]["usvs_read"]
    assert all(b >= a for windows in run.link_windows().values() for a, b in windows)


def test_same_trace_same_bytes(traces: dict[str, Path], tmp_path: Path) -> None:
    first, second = tmp_path / "a.pdf", tmp_path / "b.pdf"
    make_report(traces["m1"], first)
    make_report(traces["m1"], second)
    data = first.read_bytes()
    assert data == second.read_bytes()
    assert b"CreationDate" not in data and b"ModDate" not in data


def test_training_report(tmp_path: Path) -> None:
    trace = training_trace(tmp_path / "train.mcap")
    pdf = tmp_path / "train.pdf"
    result = make_report(trace, pdf, figures_dir=tmp_path / "figs")
    _check(result, pdf, tmp_path / "figs")
    assert result.kind == "training"
    for title in ("Returns and episode lengths", "Q values and losses", "Reward per decision",
                  "Evaluation at checkpoints"):
        assert title in result.page_titles
    from seaair.reports.data import load_training
    from seaair.reports.figures_training import eval_rows

    data = load_training(read_trace(trace))
    episodes, metrics = eval_rows(data)
    assert episodes == [19, 39, 59, 79, 99, 119]
    assert sorted(data.eval_rewards) == episodes  # the paper's Figure 18, per checkpoint
    assert data.eval_rewards[19][1].size == 50
    assert [k for k, _ in metrics][:2] == ["cross_track_mean_m", "cross_track_var_m2"]  # Table 3's rows first


def test_batch_report(tmp_path: Path) -> None:
    folder = batch_folder(tmp_path / "batch")
    pdf = tmp_path / "batch.pdf"
    result = make_report(folder, pdf)
    _check(result, pdf)
    assert result.kind == "batch"
    for title in ("Completion and success rates", "Metric distributions per variant", "Failed runs"):
        assert title in result.page_titles
    from seaair.reports.batch import load_batch

    batch = load_batch(folder)
    assert batch.grid_keys == ["eddy.noise_std"]
    assert [len(runs) for _, runs in batch.variants()] == [3, 3]


def test_a_batch_over_one_numeric_parameter_draws_its_rates_against_it(tmp_path: Path) -> None:
    folder = tmp_path / "loss"
    (folder / "runs").mkdir(parents=True)
    runs = [{"id": f"run-{i:03d}", "seed": seed, "params": {"mission.beidou_loss": loss, "seed": seed}, "status": "ok",
             "error": None, "trace": None, "wall_s": 1.0, "metrics": {"success": seed < 4 - 6 * loss}}
            for i, (loss, seed) in enumerate((p, s) for p in (0.0, 0.25, 0.5) for s in range(4))]
    (folder / "summary.json").write_text(json.dumps({"scenario": "rendezvous-paper", "runs": runs}))
    result = make_report(folder, tmp_path / "loss.pdf")
    _check(result, tmp_path / "loss.pdf")
    assert "Rates against mission.beidou_loss" in result.page_titles
    from seaair.reports.batch import load_batch
    from seaair.reports.figures_batch import rate_curves_page

    line = rate_curves_page(load_batch(folder), "mission.beidou_loss").axes[0].lines[0]
    assert list(line.get_xdata()) == [0.0, 0.25, 0.5] and list(line.get_ydata()) == [100.0, 75.0, 25.0]
    assert load_batch(batch_folder(tmp_path / "two-values")).numeric_axis() is None  # two values are no curve


def test_folder_of_traces(traces: dict[str, Path], tmp_path: Path) -> None:
    folder = tmp_path / "many"
    folder.mkdir()
    shutil.copy(traces["m1"], folder / "m1.mcap")
    training_trace(folder / "train.mcap", episodes=30)
    (folder / "broken.mcap").write_bytes(b"not a trace")
    pdf = tmp_path / "many.pdf"
    result = make_report(folder, pdf)
    _check(result, pdf)
    assert result.kind == "traces" and len(result.sources) == 3
    assert result.page_titles[0] == "Contents"
    assert any("broken.mcap" in p and "not an MCAP trace" in p for p in result.incomplete)


def test_truncated_trace_is_reported_incomplete(traces: dict[str, Path], tmp_path: Path) -> None:
    data = traces["m2"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    pdf = tmp_path / "cut.pdf"
    result = make_report(cut, pdf)
    _check(result, pdf)
    assert not result.complete and "cut.mcap" in result.incomplete[0]
    run = load_run(read_trace(cut))
    texts = " ".join(t.get_text() for t in title_page(run).texts)
    assert "INCOMPLETE" in texts
    assert "/tmp" not in (run.problem or "")  # the file's name only: same bytes wherever it lies


def test_unreadable_inputs_give_clear_errors(traces: dict[str, Path], tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("hello")
    with pytest.raises(ReportError, match="not an MCAP trace"):
        make_report(junk, tmp_path / "junk.pdf")
    header_only = tmp_path / "header.mcap"
    header_only.write_bytes(traces["m1"].read_bytes()[:8])
    with pytest.raises(ReportError, match="nothing in it is readable"):
        make_report(header_only, tmp_path / "header.pdf")
    with pytest.raises(ReportError, match="does not exist"):
        make_report(tmp_path / "missing.mcap", tmp_path / "missing.pdf")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ReportError, match="nothing to report"):
        make_report(empty, tmp_path / "empty.pdf")
    assert not (tmp_path / "junk.pdf").exists()


def test_cli(traces: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("hello")
    assert cli.main(["report", str(junk)]) == 2
    err = capsys.readouterr().err
    assert "seaair: error:" in err and "not an MCAP trace" in err and "Traceback" not in err
    out = tmp_path / "r.pdf"
    assert cli.main(["report", str(traces["m1"]), "-o", str(out), "--timings"]) == 0
    printed = capsys.readouterr().out
    assert "wrote" in printed and out.exists()
    assert re.search(r"^\s+load\s+[\d.]+ s wall", printed, re.M) and re.search(r"^\s+snapshots\s", printed, re.M)


def test_moving_average() -> None:
    y = np.arange(1.0, 6.0)
    assert np.allclose(moving_average(y, 2), [1.0, 1.5, 2.5, 3.5, 4.5])


# --- drawing dense series and placing text ----------------------------------------------------------------


def test_envelope_keeps_extremes_and_endpoints() -> None:
    from seaair.reports.style import envelope

    rng = np.random.default_rng(1)
    y = np.cumsum(rng.normal(size=100_003))
    y[31_337] += 500.0  # a one-sample spike a stride would skip
    y[77_777] -= 500.0
    y[50_000:50_010] = np.nan  # a gap
    idx = envelope(y, 2400)
    assert isinstance(idx, np.ndarray) and idx.size <= 2400
    assert np.all(np.diff(idx) > 0)  # in time order, each sample once
    assert idx[0] == 0 and idx[-1] == y.size - 1
    assert {31_337, 77_777} <= set(idx.tolist())
    assert np.nanmax(y[idx]) == np.nanmax(y) and np.nanmin(y[idx]) == np.nanmin(y)
    assert np.isnan(y[idx]).any()  # the gap stays a gap
    assert envelope(np.arange(100.0), 2400) == slice(None)  # short series: every sample


def _renderer(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return FigureCanvasAgg(fig).get_renderer()


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_vertical_labels_neither_overlap_nor_leave_the_axes() -> None:
    import matplotlib
    from matplotlib.figure import Figure

    from seaair.reports.labels import Label, vertical_labels
    from seaair.reports.style import RC_PARAMS

    with matplotlib.rc_context(RC_PARAMS):
        fig = Figure(figsize=(11.69, 8.27))
        ax = fig.add_axes((0.08, 0.6, 0.84, 0.25))
        ax.set_xlim(0, 172)
        # crowded as in a mission: launch at the very start, reads and a turn back 1 s apart, landing at the end
        xs = [0.0, 60.0, 60.1, 89.3, 116.27, 116.28, 116.3, 171.9, 172.0]
        labels = [Label(x, name) for x, name in zip(xs, ["launched", "take-off", "outbound", "usv_2 read",
                                                         "usv_0 read", "turned back", "battery empty", "landed",
                                                         "end"])]
        texts = vertical_labels(ax, labels)
        renderer = _renderer(fig)
        boxes = [t.get_window_extent(renderer) for t in texts]
    assert len(boxes) == len(labels)
    inside = ax.get_window_extent(renderer)
    for i, box in enumerate(boxes):
        assert inside.x0 <= box.x0 and box.x1 <= inside.x1 and inside.y0 <= box.y0 and box.y1 <= inside.y1, \
            texts[i].get_text()
        for j in range(i):
            assert not _overlap(box, boxes[j]), (texts[i].get_text(), texts[j].get_text())


def _page(run, name: str):
    from seaair.reports.figures_run import run_pages

    page = next(p for p in run_pages(run) if p.name == name)
    fig = page.draw()
    return fig[0] if isinstance(fig, list) else fig


def test_uav_page_labels_are_readable(traces: dict[str, Path]) -> None:
    import matplotlib

    from seaair.reports.style import RC_PARAMS

    run = load_run(read_trace(traces["m2"]))
    with matplotlib.rc_context(RC_PARAMS):
        fig = _page(run, "uav")
        renderer = _renderer(fig)
        top = fig.axes[0]
        texts = [t for t in top.texts if t.get_rotation() == 90]
        boxes = [t.get_window_extent(renderer) for t in texts]
        legend = top.get_legend().get_window_extent(renderer)
    names = {t.get_text() for t in texts}
    assert "launched" in names and any(n.endswith(" read") for n in names)
    page, frame = fig.bbox, top.get_window_extent(renderer)
    for i, box in enumerate(boxes):
        assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1
        assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
        assert not _overlap(box, legend)  # the legend hides no label
        assert not any(_overlap(box, other) for other in boxes[:i])


def test_heading_axis_has_ticks_at_any_span(traces: dict[str, Path]) -> None:
    import matplotlib

    from seaair.reports.figures_run import heading_locator
    from seaair.reports.style import RC_PARAMS

    for lo, hi in ((-47.0, 8.0), (-5.0, 5.0), (0.0, 1400.0), (-3.0, -2.9)):
        ticks = [t for t in heading_locator().tick_values(lo, hi) if lo <= t <= hi]
        assert len(ticks) >= 3, (lo, hi, ticks)
    run = load_run(read_trace(traces["m2"]))
    with matplotlib.rc_context(RC_PARAMS):
        ax = _page(run, "heading-speed").axes[0]
        lo, hi = ax.get_ylim()
        assert len([t for t in ax.get_yticks() if lo <= t <= hi]) >= 3


def test_map_legends_stay_beside_the_maps(traces: dict[str, Path]) -> None:
    import matplotlib

    from seaair.reports.style import RC_PARAMS

    run = load_run(read_trace(traces["m2"]))
    with matplotlib.rc_context(RC_PARAMS):
        for name in ("map", "rendezvous"):
            fig = _page(run, name)
            renderer = _renderer(fig)
            legend = fig.legends[0].get_window_extent(renderer)
            assert len(fig.legends[0].get_texts()) >= 10  # the crowded case this is about
            assert fig.bbox.x0 <= legend.x0 and legend.x1 <= fig.bbox.x1 and legend.y0 >= fig.bbox.y0
            for ax in fig.axes:  # maps and colour bar (with its tick labels)
                assert not _overlap(legend, ax.get_tightbbox(renderer)), name


def test_same_trace_same_bytes_with_rasterized_points(traces: dict[str, Path], tmp_path: Path) -> None:
    """Mission 2's temperature page draws its thousands of measured points as an image: still the same bytes."""
    first, second = tmp_path / "a.pdf", tmp_path / "b.pdf"
    result = make_report(traces["m2"], first)
    make_report(traces["m2"], second)
    data = first.read_bytes()
    assert data == second.read_bytes() and b"/Subtype /Image" in data
    from seaair.reports.figures_run import run_pages

    pages = [p.name for p in run_pages(load_run(read_trace(traces["m2"])))]
    assert [t.name for t in result.timings] == ["load", *pages, "finish"]  # what each step cost
    assert all(t.wall_s >= 0 and t.cpu_s >= 0 for t in result.timings)
