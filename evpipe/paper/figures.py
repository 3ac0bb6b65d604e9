"""The paper's Figs 14-21 redrawn from evpipe's results with the paper's values marked, drawn
with the report toolkit (`evpipe.report.figures`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd
from matplotlib.patches import Rectangle

from evpipe.paper.facts import NAMED, PaperFacts
from evpipe.report.document import FigureRef
from evpipe.report.figures import new_figure, save


def _trace(traces: pd.DataFrame, label: str, scenario: str) -> pd.DataFrame:
    return traces[(traces.label == label) & (traces.scenario == scenario)]


def _figure(out: Path, name: str, title: str, draw: Callable) -> FigureRef:
    fig = new_figure(7.0, 3.6)
    ax = fig.add_subplot()
    draw(ax)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    save(fig, out, name)
    return FigureRef(name, title)


def figures(out: Path, traces: pd.DataFrame, front: pd.DataFrame, wide: pd.DataFrame,
            paper: PaperFacts) -> list[FigureRef]:
    """The paper's Figs 14-21 redrawn from evpipe's results, the paper's values marked; written
    to `out` as PNG and SVG."""
    nedc = _trace(traces, "default", "nedc")
    opt = _trace(traces, "optimum", "max_speed")
    acc = _trace(traces, "optimum", "acceleration")
    red = dict(color="tab:red", ls="--", lw=1)

    def fig14(ax):
        ax.plot(nedc.time_s, nedc.speed_ref_kmh, label="NEDC reference")
        ax.plot(nedc.time_s, nedc.speed_kmh, lw=0.8, label="vehicle (default design)")
        ax.set(xlabel="time [s]", ylabel="speed [km/h]")

    def fig15(ax):
        ax.plot(nedc.time_s, nedc.soc, label="evpipe")
        for soc, text in zip(paper.nedc_soc, ("paper: start", "paper: end"), strict=True):
            ax.axhline(soc, **red, label=f"{text} {soc:g}")
        ax.set(xlabel="time [s]", ylabel="SoC")

    def fig16(ax):
        ax.plot(nedc.time_s, nedc.torque_nm, lw=0.8)
        ax.set(xlabel="time [s]", ylabel="motor torque [N.m]")

    def fig17(ax):
        ax.plot(nedc.time_s, nedc.power_kw, lw=0.8)
        ax.set(xlabel="time [s]", ylabel="battery power [kW]")

    def fig18(ax):
        sc = ax.scatter(front.battery_mass_kg, front["max_speed.peak_power_kw"], c=front.rg,
                        s=14, label="evpipe front")
        ax.figure.colorbar(sc, ax=ax, label="Rg")
        (m0, m1), (p0, p1) = paper.front_battery_mass_kg, paper.table2_peak_power_kw
        ax.add_patch(Rectangle((m0, p0), m1 - m0, p1 - p0, fill=False, ec="tab:red",
                                   ls="--", label="paper: front mass band x Table 2 P"))
        for i, label in enumerate(NAMED):
            xy = (wide.loc[label, "battery_mass_kg"], wide.loc[label, "max_speed.peak_power_kw"])
            ax.plot(*xy, "k^", ms=5)
            ax.annotate(label, xy, xytext=(-20, 8 if i % 2 else -12), textcoords="offset points",
                        fontsize=7)
        ax.set(xlabel="battery mass [kg]", ylabel="peak power, 250 s test [kW]")

    def fig19(ax):
        ax.plot(acc.time_s, acc.speed_kmh, label="acceleration test")
        ax.plot(opt.time_s, opt.speed_kmh, label="250 s max-speed test")
        v10, vmax = paper.optimum.v10_kmh[0], paper.optimum.vmax_kmh[0]
        ax.plot([10.0], [v10], "rx", label=f"paper V10 {v10:g}")
        ax.axhline(vmax, **red, label=f"paper Vmax {vmax:g}")
        ax.set(xlabel="time [s]", ylabel="speed [km/h]")

    def fig20(ax):
        ax.plot(opt.time_s, opt.soc, label="evpipe")
        ax.axhline(paper.optimum.soc_end[0], **red, label=f"paper end {paper.optimum.soc_end[0]:g}")
        ax.set(xlabel="time [s]", ylabel="SoC")

    def fig21(ax):
        ax.plot(opt.time_s, opt.power_kw, label="evpipe")
        ax.axhline(paper.optimum.peak_power_kw[0], **red,
                   label=f"paper peak {paper.optimum.peak_power_kw[0]:g} kW")
        ax.set(xlabel="time [s]", ylabel="battery power [kW]")

    specs = [
        ("fig14", "Fig. 14: NEDC reference and vehicle speed (default design)", fig14),
        ("fig15", "Fig. 15: SoC over NEDC (default design)", fig15),
        ("fig16", "Fig. 16: motor torque over NEDC (default design)", fig16),
        ("fig17", "Fig. 17: electric power over NEDC (default design)", fig17),
        ("fig18", "Fig. 18: Pareto front (evpipe) and Table 2's ranges", fig18),
        ("fig19", "Fig. 19: vehicle speed, optimal configuration", fig19),
        ("fig20", "Fig. 20: SoC, optimal configuration, 250 s test", fig20),
        ("fig21", "Fig. 21: electric power, optimal configuration, 250 s test", fig21),
    ]
    return [_figure(out, name, title, draw) for name, title, draw in specs]
