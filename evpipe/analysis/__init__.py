"""Analyses of designs a study picked, and of the model around them.

- `robustness`: re-evaluate each pick under perturbed parameters and extra scenarios;
- `verification`: re-simulate each pick with the paper's three-phase motor (`motor=pmsm_abc`);
- `sensitivity`: global sensitivity indices (SALib: Sobol', Morris) of any metric;
- `reuse`: simulate stored designs by id, export a design as a standalone config option.

Every evaluation is stored through the `Evaluator` like any other (one batch, one transaction),
in a run of its own; `pick_evaluations` links robustness and verification rows to the picks.
"""

from __future__ import annotations

import logging

from omegaconf import DictConfig

from evpipe.components.base import ConfigError

log = logging.getLogger(__name__)

#: modes of `python -m evpipe` this package runs
MODES = ("robustness", "verify", "sensitivity")


def validate(cfg: DictConfig) -> None:
    """Check the analyses a config declares before anything is simulated (one-line errors)."""
    from evpipe.analysis import robustness, sensitivity, verification

    if cfg.get("verification") is not None:
        verification.Spec.from_cfg(cfg)
    if cfg.get("robustness") is not None:
        robustness.Spec.from_cfg(cfg)
    if cfg.mode == "sensitivity":
        sensitivity.Spec.from_cfg(cfg)


def after_study(cfg: DictConfig, store, run_id: str) -> None:
    """The analyses of a finished study's picks that its config declares (none without picks)."""
    from evpipe.analysis import common, robustness, verification

    steps = [m for g, m in (("verification", verification), ("robustness", robustness))
             if cfg.get(g) is not None]
    for module in steps:
        try:
            module.run(cfg, store, run_id)
        except common.NoPicks as exc:
            log.warning("%s: %s", module.ANALYSIS, exc)
            return


def run_mode(cfg: DictConfig, store) -> tuple[str, str | None]:
    """mode=robustness|verify on the picks of `cfg.study`, or mode=sensitivity. Returns the
    analysis run and the run whose report shows it."""
    from evpipe.analysis import common, robustness, sensitivity, verification

    if cfg.mode == "sensitivity":
        run_id = sensitivity.run(cfg, store)
        return run_id, run_id
    study = common.study_run(store, cfg.get("study"))
    group, module = {"robustness": ("robustness", robustness),
                     "verify": ("verification", verification)}[cfg.mode]
    if cfg.get(group) is None:
        raise ConfigError(f"mode={cfg.mode}: choose the analysis with {group}=<option>")
    return module.run(cfg, store, study), study
