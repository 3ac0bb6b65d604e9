"""Decision rules that pick designs from a Pareto set, declared in `conf/decision/`.

Rules are pure functions over a wide DataFrame (one row per design, a `design_id` column and
`<scenario>.<metric>` or bare per-design columns); `select` runs every rule of `cfg.decision`.
"""

from evpipe.decision.filters import apply_filters, parse_filter
from evpipe.decision.objectives import (
    NoCandidates,
    Objective,
    objective_key,
    parse_objectives,
)
from evpipe.decision.rules import (
    KINDS,
    extreme,
    knee,
    lexicographic,
    min_battery_mass,
    min_gear_ratio,
    topsis,
    weighted_sum,
)
from evpipe.decision.select import candidates, declared_rules, run_rule, select, validate_rules
from evpipe.errors import DecisionError

__all__ = [
    "KINDS",
    "DecisionError",
    "NoCandidates",
    "Objective",
    "apply_filters",
    "candidates",
    "declared_rules",
    "extreme",
    "knee",
    "lexicographic",
    "min_battery_mass",
    "min_gear_ratio",
    "objective_key",
    "parse_filter",
    "parse_objectives",
    "run_rule",
    "select",
    "topsis",
    "validate_rules",
    "weighted_sum",
]
