"""Reports from a tiny study stored through the real Store and simulator."""

import os
import re
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path

import matplotlib.image
import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir

import evpipe
from evpipe.db import Store
from evpipe.report import render, select_and_trace, write_report
from evpipe.report.__main__ import main
from evpipe.report.data import non_dominated
from evpipe.report.labels import fmt, label, unit
from evpipe.runinfo import run_record

CONF = Path(__file__).resolve().parents[1] / "evpipe" / "conf"
MASS = "vehicle.mass_kg"


def compose_cfg(name: str):
    with initialize_config_dir(str(CONF), version_base=None):
        return compose("config", overrides=["~db", f"name={name}", "mode=optimize"])


def sample(n: int = 80) -> pd.DataFrame:
    """Designs in the ranges of the paper's Table 2 (some meet the constraints, most do not),
    with the vehicle mass varied too (a dotted-path variable, stored in params_json)."""
    rng = np.random.default_rng(1)
    return pd.DataFrame({"ns": rng.integers(70, 86, n), "np": rng.integers(4, 6, n),
                         "emf": rng.uniform(0.2, 0.42, n).round(3),
                         "rg": rng.uniform(4.8, 7.5, n).round(2),
                         MASS: rng.choice([1500.0, 1540.0], n)})


def store_study(store: Store, cfg, X: pd.DataFrame, pareto: bool = True) -> str:
    """Simulate X, store it as two generations with stats and (optionally) its Pareto set."""
    run_id = store.start_run(**run_record(cfg))
    res = evpipe.simulate(cfg, X)
    designs = res.designs.assign(model_hash=evpipe.model_hash(cfg, list(X.columns)))
    designs["params"] = [{MASS: float(m)} for m in designs.pop(MASS)]
    wide = res.metrics.assign(key=res.metrics["scenario"] + "." + res.metrics["metric"]).pivot(
        index="row", columns="key", values="value")
    v10, vmax = wide["acceleration.v10_kmh"], wide["acceleration.vmax_kmh"]
    ok = v10.between(55, 65) & vmax.between(115, 125) & (designs["battery_mass_kg"] < 200)
    designs["feasible"] = ok.to_numpy() & (designs["status"] == "ok")
    designs["constraint_violation"] = np.where(designs["feasible"], 0.0, 1.0)
    half = len(X) // 2
    ids = []
    for gen, part in enumerate([slice(0, half), slice(half, len(X))]):
        rows = designs.iloc[part].reset_index(drop=True)
        metrics = res.metrics[res.metrics["row"].between(part.start, part.stop - 1)]
        ids += store.write_designs(run_id, rows, metrics.assign(row=metrics["row"] - part.start),
                                   generation=gen)
        n_feasible = int(rows["feasible"].sum())
        store.write_generation(run_id, gen, len(rows), len(rows), n_feasible, 0.1 * (gen + 1))
    if pareto:
        f = np.column_stack([designs["battery_mass_kg"], -wide["max_speed.soc_end"],
                             wide["max_speed.peak_power_kw"], designs["rg"]])
        feasible = designs["feasible"].to_numpy()
        front = np.flatnonzero(feasible)[non_dominated(f[feasible])]
        store.write_pareto(run_id, [ids[i] for i in front])
    store.finish_run(run_id)
    return run_id


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    store = Store(f"duckdb:///{root / 'evpipe.duckdb'}")
    cfg = compose_cfg("tiny")
    run_id = store_study(store, cfg, sample())
    picks = select_and_trace(cfg, store, run_id)
    index = write_report(store, run_id, root / "reports", svg=True)
    yield store, cfg, run_id, picks, index
    store.close()


class Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.ids, self.tags = [], set(), []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append(tag)
        self.refs += [attrs[a] for a in ("src", "href") if a in attrs]
        if "id" in attrs:
            self.ids.add(attrs["id"])


def test_selections_and_traces_are_stored(study):
    store, cfg, run_id, picks, _ = study
    assert picks["message"].isna().all(), picks["message"].dropna().tolist()
    stored = store.read_sql(
        f"SELECT rule, design_id, rank FROM selections WHERE run_id = '{run_id}'")
    assert sorted(stored["rule"]) == sorted(cfg.decision)
    pareto = set(store.read_sql(f"SELECT design_id FROM pareto WHERE run_id = '{run_id}'")
                 ["design_id"])
    assert set(stored["design_id"]) <= pareto
    for design_id in stored["design_id"].unique():
        trace = store.traces(int(design_id))
        assert {"nedc", "acceleration", "max_speed"} <= set(trace["scenario"])
    designs = store.designs(run_id).set_index("design_id")
    light = stored.set_index("rule").loc["min_battery_mass", "design_id"]
    lightest = designs.loc[list(pareto), "battery_mass_kg"].min()
    assert designs.loc[light, "battery_mass_kg"] == lightest


def test_report_files_html_links_and_figures(study):
    store, _, run_id, picks, index = study
    out = index.parent
    assert out.parts[-2:] == ("tiny", run_id)
    assert (out / "report.md").stat().st_size > 0
    parser = Links()
    parser.feed(index.read_text())
    assert {"table", "img", "figure"} <= set(parser.tags)
    assert parser.refs
    for ref in parser.refs:
        if ref.startswith("#"):
            assert ref[1:] in parser.ids
        else:
            assert "://" not in ref and (out / ref).is_file(), ref
    names = {p.stem for p in out.glob("*.png")}
    assert {"front_matrix", "fronts_2d", "parallel", "convergence"} <= names
    assert picks["design_id"].notna().any() and "traces" in names  # every pick, one figure
    for png in out.glob("*.png"):
        drawn = matplotlib.image.imread(png)[..., :3].reshape(-1, 3)
        assert len(np.unique(drawn, axis=0)) > 16, png  # a drawn figure, not a blank canvas
        assert ET.parse(png.with_suffix(".svg")).getroot().tag.endswith("svg")
    ok = int((store.designs(run_id)["status"] == "ok").sum())
    markers = (out / "front_matrix.svg").read_text().count("<use ")
    assert markers >= ok  # every design that simulated is a point of the front matrix


def _figure_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.suffix in (".png", ".svg")}


@pytest.mark.slow
@pytest.mark.parametrize("helper", ["one core", "no fork", "helper fails"])
def test_figures_are_the_same_without_the_helper_process(study, tmp_path, monkeypatch, helper):
    store, _, run_id, _, index = study
    if helper == "one core":
        monkeypatch.setattr(render, "_cores", lambda: 1)
    elif helper == "no fork":  # macOS, Windows
        monkeypatch.setattr(render.sys, "platform", "darwin")
    else:  # the helper claims the first figure and dies: this process draws it afterwards
        _failing_helper(monkeypatch, lambda out, jobs, queue: render._claim(queue, 0))
    again = write_report(store, run_id, tmp_path / "again", svg=True)
    assert _figure_bytes(again.parent) == _figure_bytes(index.parent)


def _failing_helper(monkeypatch, work) -> None:
    """The helper does `work(out_dir, jobs, queue)`, then fails; this process starts on the
    jobs once it has failed, so that the helper's claims come first."""
    fork = render._fork

    def helper(out_dir, jobs, queue, svg):
        work(out_dir, jobs, queue)
        (queue / "error").write_text("Traceback ...\nRuntimeError: stopped")
        os._exit(1)

    def fork_and_wait(out_dir, jobs, queue, svg):
        pid = fork(out_dir, jobs, queue, svg)
        deadline = time.monotonic() + 30
        while not (queue / "error").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        return pid

    monkeypatch.setattr(render, "_helper", helper)
    monkeypatch.setattr(render, "_fork", fork_and_wait)


def tables(md: str) -> list[str]:
    """Table lines and SQL blocks of report.md."""
    return [line for line in md.splitlines() if line.startswith("|") or "SELECT" in line]


@pytest.mark.slow
def test_report_content_and_regeneration(study, tmp_path):
    store, cfg, run_id, picks, index = study
    md = (index.parent / "report.md").read_text()
    for rule in cfg.decision:
        assert f"| {rule} | 1 |" in md
    assert "number of solutions" in md and "margin acceleration.v10_kmh" in md
    assert re.search(r"\| vehicle\.mass_kg \| kg \| 15(00|40) \| 15(00|40) \|", md)
    assert f"seed {cfg.seed}" in md and evpipe.__version__ in md
    again = write_report(store, run_id, tmp_path / "again")
    assert tables(again.with_name("report.md").read_text()) == tables(md)
    n_pareto = len(store.read_sql(f"SELECT design_id FROM pareto WHERE run_id = '{run_id}'"))
    assert re.search(rf"\| number of solutions \|  \| {n_pareto} \| {n_pareto} \|", md)


def test_table_sql_reproduces_the_tables(study):
    store, _, run_id, _, index = study
    md = (index.parent / "report.md").read_text()
    blocks = re.findall(r"```sql\n(.*?)\n```", md, flags=re.S)
    assert len(blocks) >= 5
    selection_sql = next(b for b in blocks if "FROM selections s" in b)
    frame = store.read_sql(selection_sql)
    assert len(frame) == len(store.read_sql(
        f"SELECT * FROM selections WHERE run_id = '{run_id}'"))
    assert (frame.filter(like="margin ") >= 0).all().all()  # picks come from the feasible front


@pytest.mark.slow
def test_cli_latest_without_pareto_or_feasible_designs(tmp_path, capsys):
    db = tmp_path / "cli.duckdb"
    cfg = compose_cfg("nofeasible")
    with Store(f"duckdb:///{db}") as store:
        # rg = 12 makes every design too slow at 10 s: nothing is feasible
        run_id = store_study(store, cfg, sample().assign(rg=12.0).head(4), pareto=False)
    assert main(["run=latest", f"db={db}", f"out={tmp_path / 'r'}"]) == 0
    said = capsys.readouterr()
    index = Path(said.out.strip())
    assert index == tmp_path / "r" / "index.html"
    assert f"run=latest: {run_id} (experiment nofeasible, mode optimize" in said.err
    assert "no rule found a candidate; nothing was written" in said.err
    md = index.with_name("report.md").read_text()
    assert "no candidate left" in md and "computed here" in md
    assert main(["run=nope", f"db={db}"]) == 2
    assert "unknown run_id" in capsys.readouterr().err
    with pytest.raises(SystemExit) as refused:
        main(["run=latest", "colour=red"])
    assert refused.value.code == 2
    assert "unknown argument 'colour=red'" in capsys.readouterr().err
    assert main(["run=latest", f"db={tmp_path / 'missing.duckdb'}"]) == 2
    assert not (tmp_path / "missing.duckdb").exists()


def test_labels_and_formats():
    assert unit("max_speed.peak_power_kw") == "kW" and unit("acceleration.v10_kmh") == "km/h"
    assert label("max_speed.soc_end") == "max_speed: SoC end (–)"
    assert label("battery_mass_kg") == "battery mass (kg)"
    assert [fmt(v) for v in (np.int64(3), 0.72128, 151.07, float("nan"), None, True)] == [
        "3", "0.7213", "151.1", "", "", "yes"]


def test_non_dominated():
    f = np.array([[1, 3], [2, 2], [3, 1], [2, 3], [3, 3], [1, 3]], dtype=float)
    assert non_dominated(f).tolist() == [True, True, True, False, False, True]


def _drawing_jobs(tmp_path, monkeypatch) -> list:
    """Four jobs whose drawing appends "<pid> <name>" to tmp_path/drawn (from either process)
    and takes 0.3 s, so that the helper starts before this process has claimed every job."""
    from evpipe.report import figures

    def draw(out, name, make, args, svg=False):
        with open(tmp_path / "drawn", "a") as f:
            f.write(f"{os.getpid()} {name}\n")
        time.sleep(0.3)

    monkeypatch.setattr(render, "draw", draw)
    return [("convergence", figures.convergence, ()), ("parallel", figures.parallel, ()),
            ("front_matrix", figures.scatter_matrix, ()), ("traces", figures.traces, ())]


def _drawn(tmp_path) -> list[tuple[bool, str]]:
    """(drawn by this process, name) per drawing, in order."""
    rows = [line.split() for line in (tmp_path / "drawn").read_text().splitlines()]
    return [(int(pid) == os.getpid(), name) for pid, name in rows]


@pytest.mark.skipif(not render._can_fork(), reason="the helper forks on Linux with 2+ cores")
def test_each_figure_is_drawn_once_by_one_of_the_two_processes(tmp_path, monkeypatch):
    jobs = _drawing_jobs(tmp_path, monkeypatch)
    assert [j[0] for j in render.longest_first(jobs)] == [
        "front_matrix", "traces", "parallel", "convergence"]
    render.draw_all(tmp_path, jobs)
    drawn = _drawn(tmp_path)
    assert sorted(name for _, name in drawn) == sorted(j[0] for j in jobs)
    assert {here for here, _ in drawn} == {True, False}  # the helper drew some of them


@pytest.mark.skipif(not render._can_fork(), reason="the helper forks on Linux with 2+ cores")
def test_what_a_failed_helper_claimed_is_drawn_here(tmp_path, monkeypatch, caplog):
    """The helper claims the first two jobs, finishes the first, then fails."""
    jobs = _drawing_jobs(tmp_path, monkeypatch)
    order = [j[0] for j in render.longest_first(jobs)]

    def work(out, jobs, queue):
        render._claim(queue, 0)
        render.draw(out, *jobs[0])
        (queue / "done-0").touch()
        render._claim(queue, 1)

    _failing_helper(monkeypatch, work)
    with caplog.at_level("INFO", logger=render.__name__):
        render.draw_all(tmp_path, jobs)
    assert _drawn(tmp_path) == [(False, order[0]), (True, order[2]), (True, order[3]),
                                (True, order[1])]
    assert "figure helper failed (RuntimeError: stopped)" in caplog.text


def test_reports_and_studies_freeze_the_heap_only_while_they_run():
    """Inside `frozen()` collections skip the objects alive on entry; nesting unfreezes once."""
    import gc

    from evpipe.heap import frozen

    before = gc.get_freeze_count()
    kept = [[] for _ in range(100)]
    with frozen():
        assert gc.get_freeze_count() >= before + len(kept)
        with frozen():
            pass
        assert gc.get_freeze_count() >= before + len(kept)
    assert gc.get_freeze_count() == before


def test_below_reference_names_every_test_a_design_missed():
    from evpipe.report.data import below_reference

    wide = pd.DataFrame({"a.max_speed_kmh": [100.0, 118.0, 130.0],
                         "b.max_speed_kmh": [50.0, 60.0, 48.0]})
    missed = below_reference(wide, [("a", 120.0), ("b", 60.0)])
    assert missed.tolist() == ["a, b", "a", "b"]
    assert below_reference(wide, []).tolist() == ["", "", ""]


def test_the_report_modules_import_only_what_draws():
    """Importing the figure code must not pull in the simulator, numba or the database (the
    public API is imported on first use), and the public API stays reachable."""
    code = ("import sys, evpipe.report.render; heavy = ['numba', 'sqlalchemy', 'duckdb', "
            "'evpipe.sim.api', 'evpipe.report.write']; "
            "print([m for m in heavy if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    assert evpipe.simulate.__module__ == "evpipe.sim.api" and "simulate" in dir(evpipe)
    assert write_report.__module__ == "evpipe.report.write"
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        evpipe.nothing  # noqa: B018


def test_parallel_draws_the_pareto_set_as_one_collection_under_the_picks():
    from matplotlib.collections import LineCollection

    from evpipe.report import figures

    front = pd.DataFrame({"design_id": [1, 2, 3], "ns": [60, 80, 100], "emf": [0.2, 0.4, 0.3]})
    picks = pd.DataFrame({"rule": ["knee"], "design_id": [2]})
    ax = figures.parallel(front, ["ns", "emf"], picks, {"knee": "red"}).axes[0]
    (designs,) = [c for c in ax.collections if isinstance(c, LineCollection)]
    scaled = [s[:, 1] for s in designs.get_segments()]  # each design scaled to the set's range
    np.testing.assert_allclose(scaled, [[0, 0], [0.5, 1], [1, 0.5]])
    pick = [line for line in ax.lines if line.get_color() == "red"]
    assert len(pick) == 1 and pick[0].get_zorder() >= designs.get_zorder()


def test_png_only_unless_svg_is_asked_for(study, tmp_path):
    store, _, run_id, _, _ = study
    index = write_report(store, run_id, out_dir=tmp_path / "png")
    assert index == tmp_path / "png" / "index.html"
    assert not list(index.parent.glob("*.svg")) and list(index.parent.glob("*.png"))
    parser = Links()
    parser.feed(index.read_text())
    assert not [r for r in parser.refs if r.endswith(".svg")]


def test_designs_below_a_reference_speed_are_marked(study):
    store, _, run_id, _, index = study
    md = (index.parent / "report.md").read_text()
    blocks = re.findall(r"```sql\n(.*?)\n```", md, flags=re.S)
    front = store.read_sql(next(b for b in blocks if "group_size" in b))
    top = store.metrics(run_id, wide=True).set_index("design_id")["max_speed.max_speed_kmh"]
    reached = front.set_index("design_id")["reached max_speed 120 km/h"]
    assert set(reached) <= {"yes", "no"}
    expected = np.where(top.loc[reached.index] < 120 - 1.0, "no", "yes")
    assert (reached.to_numpy() == expected).all()
    if (reached == "no").any():
        assert "Pareto designs do not reach 120 km/h in the max_speed test" in md


def test_pareto_table_groups_near_duplicates(study):
    store, cfg, run_id, _, index = study
    md = (index.parent / "report.md").read_text()
    blocks = re.findall(r"```sql\n(.*?)\n```", md, flags=re.S)
    front = store.read_sql(next(b for b in blocks if "group_size" in b))
    n_pareto = len(store.read_sql(f"SELECT design_id FROM pareto WHERE run_id = '{run_id}'"))
    assert front["group_size"].sum() == n_pareto
    bins = {v.name: (v.low, v.high) for v in cfg.problem.variables}
    key = front[["ns", "np"]].assign(
        emf=((front["emf"] - bins["emf"][0]) * 100 / (bins["emf"][1] - bins["emf"][0])).round(),
        rg=((front["rg"] - bins["rg"][0]) * 100 / (bins["rg"][1] - bins["rg"][0])).round())
    assert not key.duplicated().any()  # one row per group


def test_pick_numbers_never_overlap():
    from evpipe.report import figures

    close = np.array([0.5, 0.5001, 0.5002, 0.1, 0.98, 0.99])
    placed = figures.spread(close, gap=0.07)
    assert (np.diff(np.sort(placed)) >= 0.07 - 1e-12).all()
    assert placed.min() >= 0 and placed.max() <= 1
    assert (np.argsort(placed, kind="stable") == np.argsort(close, kind="stable")).all()
    many = figures.spread(np.zeros(30), gap=0.07)  # more than fit: spaced evenly over [0, 1]
    assert np.allclose(np.diff(np.sort(many)), 1 / 29)


def test_cli_latest_prefers_the_newest_optimisation_and_says_so(study, tmp_path, capsys):
    store, cfg, run_id, _, _ = study
    later = store.start_run(**{**run_record(cfg), "mode": "simulate"})
    store.finish_run(later)
    assert store.latest_run() == later
    assert main(["run=latest", f"db={store.db.url}", f"out={tmp_path / 'latest'}",
                 "select=never"]) == 0
    said = capsys.readouterr()
    assert f"run=latest: {run_id} (experiment tiny, mode optimize, finished" in said.err
    assert Path(said.out.strip()) == tmp_path / "latest" / "index.html"


def test_cli_says_it_wrote_the_picks_into_the_database(tmp_path, capsys):
    db = tmp_path / "picks.duckdb"
    with Store(f"duckdb:///{db}") as store:
        run_id = store_study(store, compose_cfg("unpicked"), sample())
    assert main([f"run={run_id}", f"db={db}", f"out={tmp_path / 'r'}"]) == 0
    err = capsys.readouterr().err
    with Store(str(db), read_only=True) as store:
        n = len(store.read_sql(f"SELECT * FROM selections WHERE run_id = '{run_id}'"))
    assert n > 0
    assert f"run {run_id} had no stored picks: applied its decision rules; wrote {n} pick(s)" in err
    assert str(db) in err


def test_cli_help(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    assert capsys.readouterr().out.startswith("`evpipe-report run=<run_id|latest>")


def test_the_report_canvas_and_its_tick_locator_draw_matplotlibs_pixels():
    """`agg.Canvas` draws text with less Python per glyph and `figures.ViewTicks` makes no tick
    outside the view: the pixels are matplotlib's own (text rotated, mathtext and unicode too)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    from evpipe.report import agg, figures

    def draw(canvas, locator):
        fig = Figure(figsize=(4, 3), dpi=110)
        canvas(fig)
        ax = fig.subplots()
        ax.plot([0.13, 0.97], [2.1, 7.9])
        ax.xaxis.set_major_locator(locator(5))
        ax.yaxis.set_major_locator(locator(5))
        ax.set(xlabel="motor torque (N·m)", ylabel="SoC (–)", title=r"$\eta_{motor}$ = 0.93")
        ax.annotate("design 12", (0.5, 5.0), rotation=30)
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba()).copy(), fig.canvas.renderer, ax

    ours, renderer, ax = draw(agg.Canvas, figures.ViewTicks)
    theirs, _, stock = draw(FigureCanvasAgg, MaxNLocator)
    assert np.array_equal(ours, theirs)
    if hasattr(RendererAgg, "_draw_text_glyphs_and_boxes"):
        assert isinstance(renderer, agg.Renderer)
    low, high = ax.get_xlim()
    kept = ax.xaxis.get_major_locator()()
    made = stock.xaxis.get_major_locator()()
    assert ((kept >= low) & (kept <= high)).all() and len(kept) < len(made)
