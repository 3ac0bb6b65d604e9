"""A summary of the Pareto set like the paper's Table 2: ranges and number of solutions."""

from __future__ import annotations

import pandas as pd
from tabulate import tabulate

from evpipe.problem import Problem


def pareto_table(problem: Problem, pareto: pd.DataFrame) -> pd.DataFrame:
    """Min and max over the Pareto set of every variable, objective and constrained quantity.

    Values keep the units of their names (kg, kW, km/h); the last row counts the solutions.
    """
    keys = list(dict.fromkeys([*problem.names, *problem.keys]))
    rows = [
        {
            "quantity": key,
            "min": pareto[key].astype(float).min(),
            "max": pareto[key].astype(float).max(),
        }
        for key in keys
    ]
    rows.append({"quantity": "number of solutions", "min": len(pareto), "max": len(pareto)})
    return pd.DataFrame(rows)


def format_table(table: pd.DataFrame, feasible: bool) -> str:
    """The table as aligned text ('min-max' per quantity), flagged when nothing was feasible."""
    *ranges, count = table[["quantity", "min", "max"]].itertuples(index=False)
    lines = [[q, f"{lo:.4g}" if lo == hi else f"{lo:.4g} - {hi:.4g}"] for q, lo, hi in ranges]
    lines.append([count.quantity, str(int(count.min))])
    title = "Pareto set" if feasible else "No feasible design: the least infeasible design"
    return f"{title}\n" + tabulate(lines, headers=["quantity", "range"], tablefmt="simple")
