"""Report figures, drawn with matplotlib's object API (Agg canvas, no pyplot, no display).

Every figure takes plain DataFrames: `wide` (one row per design, a boolean `front` column,
`feasible`, `status`), `picks` (rule, design_id) and a rule -> colour map.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from evpipe.report.agg import Canvas
from evpipe.report.labels import (
    BELOW_COLOUR,
    FEASIBLE_COLOUR,
    INFEASIBLE_COLOUR,
    PARETO_COLOUR,
    label,
)

matplotlib.rcParams["svg.hashsalt"] = "evpipe"  # stable SVG ids: same data, same file
STYLE = {"font.size": 9, "axes.grid": True, "grid.alpha": 0.3, "axes.titlesize": 10}


def new_figure(width_in: float, height_in: float, layout: str | None = "constrained") -> Figure:
    fig = Figure(figsize=(width_in, height_in), layout=layout)
    Canvas(fig)
    return fig


def fixed_margins(fig: Figure, left_in: float, right_in: float, top_in: float,
                  bottom_in: float, wspace: float, hspace: float) -> None:
    """Place a figure's subplots with margins in inches (instead of a layout engine)."""
    width_in, height_in = fig.get_size_inches()
    fig.subplots_adjust(left=left_in / width_in, right=1 - right_in / width_in,
                        top=1 - top_in / height_in, bottom=bottom_in / height_in,
                        wspace=wspace, hspace=hspace)


def save(fig: Figure, out_dir: Path, name: str, svg: bool = True) -> list[str]:
    """Write `name`.png and, with `svg`, `name`.svg (no timestamps: reruns give the same files).
    PNGs are compressed at zlib level 3: within 10 % of the size at the default level 6 for these
    figures, and saving one takes about a tenth less time."""
    fig.savefig(out_dir / f"{name}.png", dpi=110, metadata={"Software": None},
                pil_kwargs={"compress_level": 3})
    if not svg:
        return [f"{name}.png"]
    fig.set_layout_engine("none")  # keep the layout just computed: the SVG matches, and faster
    fig.savefig(out_dir / f"{name}.svg", metadata={"Date": None, "Creator": None})
    return [f"{name}.png", f"{name}.svg"]


BELOW = "Pareto, below a reference speed"


def _classes(wide: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Designs that simulated, split into infeasible, feasible (off the front), front, and the
    front's designs that did not reach a test's reference speed (when there are any)."""
    ok = wide[wide["status"] == "ok"]
    feasible = ok["feasible"].fillna(False).astype(bool)
    below = ok["below_reference"].astype(bool) if "below_reference" in ok else False
    classes = {
        "infeasible": ok[~feasible],
        "feasible": ok[feasible & ~ok["front"]],
        "Pareto front": ok[ok["front"] & ~below],
        BELOW: ok[ok["front"] & below],
    }
    return {name: rows for name, rows in classes.items() if name != BELOW or len(rows)}


_CLASS_STYLE = {
    "infeasible": dict(color=INFEASIBLE_COLOUR, marker="x", s=10, alpha=0.5, linewidths=0.7),
    "feasible": dict(color=FEASIBLE_COLOUR, marker="o", s=10, alpha=0.7, linewidths=0),
    "Pareto front": dict(color=PARETO_COLOUR, marker="o", s=18, linewidths=0),
    BELOW: dict(color=BELOW_COLOUR, marker="v", s=22, linewidths=0),
}


def pick_points(wide: pd.DataFrame, picks: pd.DataFrame) -> pd.DataFrame:
    """The selected designs' rows with their rule (one row per rule and design)."""
    return picks[["rule", "design_id"]].merge(wide, on="design_id", how="inner")


def _scatter(ax, classes, points, colours, x: str, y: str) -> None:
    """One objective pair: design classes (`_classes`), then each rule's pick (`pick_points`)
    as a ring in its colour."""
    for name, rows in classes.items():
        ax.scatter(rows[x], rows[y], label=name, rasterized=len(rows) > 500, **_CLASS_STYLE[name])
    groups = list(points.groupby("rule", sort=False))
    for i, (rule, rows) in enumerate(groups):  # concentric rings: every rule stays visible
        ax.scatter(rows[x], rows[y], s=40 + 30 * (len(groups) - i), facecolors="none",
                   edgecolors=colours.get(rule, "black"), linewidths=1.4, label=rule, zorder=3)


def pick_numbers(points: pd.DataFrame) -> pd.DataFrame:
    """One row per picked design: its number (1, 2, ... in pick order), its rules, and a `*`
    when it did not reach a reference speed."""
    rows = []
    for k, (design_id, picks) in enumerate(points.groupby("design_id", sort=False), start=1):
        below = bool(picks["below_reference"].iloc[0]) if "below_reference" in picks else False
        rows.append({"design_id": design_id, "number": f"{k}{'*' if below else ''}",
                     "rules": ", ".join(picks["rule"])})
    return pd.DataFrame(rows, columns=["design_id", "number", "rules"])


def spread(positions: np.ndarray, gap: float) -> np.ndarray:
    """Positions in [0, 1], kept in order and moved apart to at least `gap` from each other."""
    order = np.argsort(positions, kind="stable")
    placed = np.clip(positions[order], 0.0, 1.0)
    gap = min(gap, 1.0 / max(len(placed) - 1, 1))
    for i in range(1, len(placed)):
        placed[i] = max(placed[i], placed[i - 1] + gap)
    if len(placed):
        placed[-1] = min(placed[-1], 1.0)
    for i in range(len(placed) - 2, -1, -1):
        placed[i] = min(placed[i], placed[i + 1] - gap)
    out = np.empty_like(placed)
    out[order] = placed
    return out


def _callouts(ax, points, numbers: pd.DataFrame, colours, x: str, y: str) -> None:
    """Each pick's number in a column right of the axes, joined to its design by a thin line:
    numbers never overlap, however close the designs lie. The line runs from the design to the
    number's left edge, unclipped and unshrunk (clipping an arrow by the text's box took an
    eighth of the figure's drawing time)."""
    ax.autoscale_view()
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    where = points.drop_duplicates("design_id").set_index("design_id")
    rows = numbers[numbers["design_id"].isin(where.index)]
    if rows.empty:
        return
    px = where.loc[rows["design_id"], x].to_numpy(float)
    py = where.loc[rows["design_id"], y].to_numpy(float)
    ty = spread((py - y0) / (y1 - y0), gap=0.07)
    for (_, row), xi, yi, ti in zip(rows.iterrows(), px, py, ty, strict=True):
        colour = colours.get(where.loc[row["design_id"], "rule"], "black")
        ax.annotate(row["number"], (xi, yi), xytext=(1.02, ti), textcoords="axes fraction",
                    fontsize=7, va="center", color=colour, annotation_clip=False,
                    arrowprops=dict(arrowstyle="-", color=colour, linewidth=0.5, alpha=0.7,
                                    relpos=(0.0, 0.5), patchA=None, shrinkA=0, shrinkB=0))
    ax.set(xlim=(x0, x1), ylim=(y0, y1))


def scatter_matrix(wide, keys: Sequence[str], picks, colours) -> Figure:
    """Every pair of objectives (lower triangle): infeasible, feasible and Pareto designs,
    picks ringed. The diagonal holds each objective's histogram over the Pareto set, drawn in
    the row's own scale; rows share their y axis and columns their x axis, so every row's
    objective is labelled on the left, every column's at the bottom.

    The front figures have fixed labels too, so they use fixed margins like `traces`. Only the
    axes drawn are made (no hidden upper triangle, no twin axes): axes and their ticks are
    most of a figure's drawing time.
    """
    m = len(keys)
    size = max(2.6 * m, 5.0)
    classes, points = _classes(wide), pick_points(wide, picks)
    front = wide[wide["front"] & (wide["status"] == "ok")]
    with matplotlib.rc_context(STYLE):
        fig = new_figure(size, size, layout=None)
        fixed_margins(fig, 0.8, 0.15, 0.55, 0.55, wspace=0.12, hspace=0.12)
        grid = fig.add_gridspec(m, m)
        axes: dict[tuple[int, int], object] = {}
        for i, y in enumerate(keys):
            for j, x in enumerate(keys[: i + 1]):
                ax = axes[i, j] = fig.add_subplot(
                    grid[i, j], sharex=axes.get((j, j)), sharey=axes.get((i, 0)))
                if i != j:
                    _scatter(ax, classes, points, colours, x, y)
                _few_ticks(ax)
                ax.set_ylabel(label(y) if j == 0 else "")
                ax.set_xlabel(label(x) if i == m - 1 else "")
                ax.label_outer()
        if m > 1:  # the first row and the last column hold only a histogram: the objective's
            axes[0, 0].set_ylim(axes[m - 1, 0].get_xlim())  # range comes from the scatters
            axes[m - 1, m - 1].set_xlim(axes[m - 1, 0].get_ylim())
        for i, key in enumerate(keys):
            _histogram(axes[i, i], front[key].dropna().to_numpy(float))
        handles, names = axes[1 if m > 1 else 0, 0].get_legend_handles_labels()
        fig.legend(handles, names, loc="upper right", ncols=2,
                   bbox_to_anchor=(1 - 0.15 / size, 1 - 0.55 / size))
    return fig


class ViewTicks(MaxNLocator):
    """`MaxNLocator` without the locations outside the view: matplotlib makes a tick (two lines,
    a grid line and two labels) for every location and draws only those inside."""

    def __call__(self):
        locs = super().__call__()
        low, high = sorted(self.axis.get_view_interval())
        slack = 1e-9 * (high - low)
        return locs[(locs >= low - slack) & (locs <= high + slack)]


def _few_ticks(ax, n: int = 5) -> None:
    """At most `n` intervals per axis: fewer tick objects to make and draw."""
    ax.xaxis.set_major_locator(ViewTicks(n))
    ax.yaxis.set_major_locator(ViewTicks(n))


def _histogram(ax, values: np.ndarray) -> None:
    """A histogram of `values` filling the lower 90 % of the axes' y range (its counts have no
    axis of their own: the y axis is the row's objective)."""
    low, high = ax.get_ylim()
    if len(values):
        counts, edges = np.histogram(values, bins=12)
        heights = low + 0.9 * (high - low) * counts / max(counts.max(), 1)
        ax.stairs(heights, edges, baseline=low, fill=True, color=PARETO_COLOUR, alpha=0.8)
    ax.set_ylim(low, high)


def paper_pairs(keys: Sequence[str]) -> list[tuple[str, str]]:
    """Objective pairs of the 2-D fronts (the paper's Fig. 18 pairs f1-f2 and f3-f4)."""
    pairs = [(keys[i], keys[i + 1]) for i in range(0, len(keys) - 1, 2)]
    if len(keys) % 2 and len(keys) > 1:
        pairs.append((keys[-1], keys[0]))
    return pairs


def fronts_2d(wide, keys: Sequence[str], picks, colours) -> Figure:
    """The 2-D fronts in objective pairs; each picked design numbered in a column beside the
    axes (`_callouts`), the numbers explained below the plots."""
    pairs = paper_pairs(keys)
    classes, points = _classes(wide), pick_points(wide, picks)
    numbers = pick_numbers(points)
    key_rows = max(len(numbers), 1)
    with matplotlib.rc_context(STYLE):
        fig = new_figure(5.6 * len(pairs), 4.6 + 0.16 * key_rows, layout=None)
        fixed_margins(fig, 0.75, 0.45, 0.6, 0.55 + 0.16 * key_rows, wspace=0.35, hspace=0.0)
        for ax, (x, y) in zip(fig.subplots(1, len(pairs), squeeze=False)[0], pairs, strict=True):
            _scatter(ax, classes, points, colours, x, y)
            _few_ticks(ax, 6)
            _callouts(ax, points, numbers, colours, x, y)
            ax.set(xlabel=label(x), ylabel=label(y))
        handles, names = fig.axes[0].get_legend_handles_labels()
        fig.legend(handles, names, loc="upper center", ncols=min(len(names), 5))
        lines = [f"{r.number}  design {r.design_id}: {r.rules}" for r in numbers.itertuples()]
        if numbers["number"].str.endswith("*").any():
            lines.append("*  did not reach a test's reference speed")
        fig.text(0.75 / fig.get_figwidth(), 0.08 / fig.get_figheight(), "\n".join(lines),
                 fontsize=7, va="bottom", linespacing=1.35)
    return fig


def parallel(front: pd.DataFrame, columns: Sequence[str], picks, colours) -> Figure:
    """Parallel coordinates of the Pareto set, each axis scaled to its range over the set;
    designs below a test's reference speed in their own colour."""
    values = front[list(columns)].astype(float)
    low, high = values.min(), values.max()
    span = (high - low).replace(0, 1.0)
    scaled = (values - low) / span
    with matplotlib.rc_context(STYLE):
        fig = new_figure(max(1.5 * len(columns), 7.0), 4.8)
        ax = fig.subplots()
        x = np.arange(len(columns))
        rows = np.stack(np.broadcast_arrays(x, scaled.to_numpy()), axis=-1)
        below = (front["below_reference"].astype(bool).to_numpy() if "below_reference" in front
                 else np.zeros(len(front), dtype=bool))
        ax.add_collection(LineCollection(  # one artist, drawn like a Line2D per design
            rows, colors=np.where(below, BELOW_COLOUR, PARETO_COLOUR), alpha=0.35,
            linewidths=0.8, zorder=Line2D.zorder,
            capstyle=matplotlib.rcParams["lines.solid_capstyle"],
            joinstyle=matplotlib.rcParams["lines.solid_joinstyle"]))
        picked = pick_points(front, picks)
        for rule, rows in picked.groupby("rule", sort=False):
            pos = front.index[front["design_id"].isin(rows["design_id"])]
            for row in scaled.loc[pos].to_numpy():
                ax.plot(x, row, color=colours.get(rule, "black"), linewidth=2.2, label=rule)
        for i, col in enumerate(columns):
            ax.axvline(i, color="black", linewidth=0.6)
            ax.annotate(f"{high[col]:.4g}", (i, 1.0), xytext=(0, 4), textcoords="offset points",
                        ha="center", fontsize=7)
            ax.annotate(f"{low[col]:.4g}", (i, 0.0), xytext=(0, -11), textcoords="offset points",
                        ha="center", fontsize=7)
        ax.set_xticks(x, [label(c).replace(": ", ":\n").replace(" (", "\n(") for c in columns],
                      fontsize=7)
        ax.set(ylim=(-0.08, 1.08), yticks=[], ylabel="scaled to range over the Pareto set")
        handles, names = ax.get_legend_handles_labels()
        unique = dict(zip(names, handles, strict=True))
        if below.any():
            unique = {"Pareto design": Line2D([], [], color=PARETO_COLOUR), BELOW: Line2D(
                [], [], color=BELOW_COLOUR), **unique}
        if unique:
            ax.legend(unique.values(), unique.keys(), loc="upper left", bbox_to_anchor=(1.01, 1))
    return fig


def convergence(generations: pd.DataFrame) -> Figure:
    """Hypervolume and feasible share per generation."""
    with matplotlib.rc_context(STYLE):
        fig = new_figure(7.0, 5.0, layout=None)
        fixed_margins(fig, 0.8, 0.2, 0.35, 0.55, wspace=0.0, hspace=0.35)
        top, bottom = fig.subplots(2, 1, sharex=True)
        top.plot(generations["generation"], generations["hypervolume"], marker="o", ms=3,
                 color=PARETO_COLOUR)
        top.set(ylabel="hypervolume (–)",
                title="Hypervolume of the feasible front (normalised objectives)")
        bottom.plot(generations["generation"], 100 * generations["feasible_share"], marker="o",
                    ms=3, color="#2ca02c")
        bottom.set(xlabel="generation (–)", ylabel="feasible share (%)", ylim=(0, 105),
                   title="Feasible share of each generation's evaluations")
        bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
    return fig


#: rows of the trace figure: (column, y label) per channel.
TRACE_ROWS = (("speed_kmh", "speed (km/h)"), ("soc", "state of charge (–)"),
              ("torque_nm", "motor torque (N·m)"), ("power_kw", "battery power (kW)"))


def traces(picked: Sequence[tuple[str, str, pd.DataFrame]]) -> Figure:
    """Per scenario (column): speed (with the reference), SoC, motor torque and battery power
    (rows) of every picked design, one colour each; `picked` holds (legend label, colour,
    trace) per design. One figure for all picks: the same axes serve every design.

    Its labels are fixed, so fixed margins replace the constrained layout, which took about
    half of the figure's time.
    """
    scenarios = list(dict.fromkeys(s for _, _, t in picked for s in t["scenario"]))
    with matplotlib.rc_context(STYLE):
        legend_in = 0.2 * ((len(picked) + 2) // 2)  # two columns, the reference line too
        fig = new_figure(max(4.0 * len(scenarios), 8.0), 8.2 + legend_in, layout=None)
        fixed_margins(fig, 0.75, 0.15, 0.35 + legend_in, 0.5, wspace=0.22, hspace=0.12)
        axes = fig.subplots(len(TRACE_ROWS), len(scenarios), squeeze=False, sharex="col")
        for j, scen in enumerate(scenarios):
            reference = None
            for name, colour, trace in picked:
                rows = trace[trace["scenario"] == scen]
                if reference is None and rows["speed_ref_kmh"].abs().gt(0).any():
                    reference = rows  # full-demand tests (acceleration) follow no reference
                for i, (col, _) in enumerate(TRACE_ROWS):
                    axes[i, j].plot(rows["time_s"], rows[col], color=colour, linewidth=0.9,
                                    label=name)
            if reference is not None:
                axes[0, j].plot(reference["time_s"], reference["speed_ref_kmh"], "--",
                                color="black", linewidth=0.8, label="reference speed")
            for i, (_, ylabel) in enumerate(TRACE_ROWS):
                _few_ticks(axes[i, j])
                axes[i, j].set_ylabel(ylabel if j == 0 else "")
            axes[0, j].set_title(scen)
            axes[-1, j].set_xlabel("time (s)")
        handles, names = axes[0, -1].get_legend_handles_labels()
        fig.legend(handles, names, loc="upper center", ncols=2, fontsize=7.5, frameon=False)
    return fig
