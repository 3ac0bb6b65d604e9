"""The run directory's part of the output contract: `designs.csv` and `metrics.csv`.

Every run writes both into its Hydra run directory: designs.csv has one row per evaluated design
(design_id, label, ns, np, emf, rg, battery_mass_kg, status, failure_reason), metrics.csv one row
per design, scenario and metric (design_id, scenario, metric, value). A design point's label is
its `design.points` label; a study's or a calibration's designs are labelled
`g<generation>-<position in the generation>`.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from evpipe.contract import ALIASES

DESIGN_COLUMNS = ["design_id", "label", *ALIASES, "battery_mass_kg", "status", "failure_reason"]


def write_outputs(wide: pd.DataFrame, labels: list[str], out_dir: Path,
                  variables: list[str] = ()) -> None:
    """designs.csv and metrics.csv of wide results (one row per design, `<scenario>.<metric>`
    columns; dotted `variables` are design parameters, not metrics)."""
    designs = wide.assign(label=labels)[DESIGN_COLUMNS]
    designs.to_csv(Path(out_dir) / "designs.csv", index=False)
    metric_cols = [c for c in wide.columns if "." in c and c not in variables]
    long = wide.melt(id_vars=["design_id"], value_vars=metric_cols, var_name="key")
    long[["scenario", "metric"]] = long["key"].str.split(".", n=1, expand=True)
    long[["design_id", "scenario", "metric", "value"]].to_csv(Path(out_dir) / "metrics.csv",
                                                             index=False)


def write_stored_outputs(store, run_id: str, out_dir: Path) -> None:
    """designs.csv and metrics.csv of every design a run stored (a study, a calibration)."""
    designs = store.designs(run_id)
    wide = designs.merge(store.metrics(run_id, wide=True), on="design_id", how="left")
    write_outputs(wide, generation_labels(designs), out_dir)


def generation_labels(designs: pd.DataFrame) -> list[str]:
    """`g<generation>-<position>` for each stored design (in design_id order)."""
    position = designs.groupby("generation", dropna=False).cumcount()
    return [f"g{g}-{k}" for g, k in zip(designs["generation"], position, strict=True)]
