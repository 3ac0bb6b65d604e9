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

from evpipe.errors import ConfigError

log = logging.getLogger(__name__)

#: modes of `evpipe` this package runs
MODES = ("robustness", "verify", "sensitivity")


def validate(cfg: DictConfig) -> None:
    """Check the analyses a config declares before anything is simulated (one-line errors)."""
    from evpipe.analysis import robustness, verification

    if cfg.get("verification") is not None:
        verification.Spec.from_cfg(cfg)
    if cfg.get("robustness") is not None:
        robustness.Spec.from_cfg(cfg)
    if cfg.mode == "sensitivity":  # imported only here: SALib brings scipy.stats (seconds)
        from evpipe.analysis import sensitivity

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


def run_mode(cfg: DictConfig, store, out_dir=None) -> str:
    """The runner of mode=robustness|verify (the picks of `cfg.study`) and mode=sensitivity;
    then the report that shows the analysis when `report` is true. Returns the run_id."""
    from evpipe import report
    from evpipe.analysis import common, robustness, sensitivity, verification

    if cfg.mode == "sensitivity":
        run_id = shown = sensitivity.run(cfg, store)
    else:
        shown = common.study_run(store, cfg.get("study"))
        group, module = {"robustness": ("robustness", robustness),
                         "verify": ("verification", verification)}[cfg.mode]
        if cfg.get(group) is None:
            raise ConfigError(f"mode={cfg.mode}: choose the analysis with {group}=<option>")
        run_id = module.run(cfg, store, shown)
    if cfg.report:
        print(f"report: {report.write_report(store, shown)}")
    return run_id
