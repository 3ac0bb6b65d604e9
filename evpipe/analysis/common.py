"""What the analyses share: the study they analyse, its picks, config options and their runs."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf

from evpipe.components import COMPONENTS
from evpipe.components.base import check_value, numeric_fields
from evpipe.config import CONF_DIR, load_config
from evpipe.contract import ALIASES
from evpipe.errors import ConfigError
from evpipe.problem import Constraint, Problem

#: config path -> range and unit of every numeric simulation parameter
PARAMETER_META = {f"{section}.{f.name}": f.metadata for section, cls in COMPONENTS.items()
                  for f in numeric_fields(cls)}


def setting(section: str, spec: dict, key: str, default, low: float, high: float,
            integer: bool = True, unit: str = "") -> float | int:
    """`spec[key]` (or `default`) checked against its declared range, as component parameters
    are (`check_value`: a one-line error naming `section.key`)."""
    meta = {"low": low, "high": high, "unit": unit, "integer": integer}
    value = check_value(f"{section}.{key}", spec.get(key, default), meta)
    return int(value) if integer else value


class NoPicks(ConfigError):
    """The study has no stored picks to analyse."""


def compose_options(options: dict[str, str]) -> dict[str, dict]:
    """The values of options of config groups ({group: option or [option, ...]}) from the config
    tree evpipe ships, as `group=option` overrides would give them. Options without a defaults
    list are read as they are; otherwise the tree is composed (defaults lists followed)."""
    wanted = {g: o.strip("[]").split(",") if o.startswith("[") else [o]
              for g, o in options.items()}
    files = {g: [CONF_DIR / g / f"{name.strip()}.yaml" for name in names]
             for g, names in wanted.items()}
    missing = [f"{g}={p.stem}" for g, paths in files.items() for p in paths if not p.exists()]
    if missing:
        allowed = sorted(p.stem for p in (CONF_DIR / missing[0].split("=")[0]).glob("*.yaml"))
        raise ConfigError(f"{missing[0]}: no such option; allowed: {', '.join(allowed)}")
    loaded = {g: [OmegaConf.load(p) for p in paths] for g, paths in files.items()}
    if any("defaults" in part for parts in loaded.values() for part in parts):
        return _composed(options)
    return {g: OmegaConf.to_container(OmegaConf.merge(*parts), resolve=True)
            for g, parts in loaded.items()}


def _composed(options: dict[str, str]) -> dict[str, dict]:
    """`compose_options` by composing the root config with the options as overrides."""
    overrides = [f"{group}={option}" for group, option in options.items()]
    try:
        cfg = load_config(overrides)
    except HydraException as exc:
        raise ConfigError(f"{' '.join(overrides)}: {str(exc).splitlines()[0]}") from exc
    return {group: OmegaConf.to_container(cfg[group], resolve=True) for group in options}


def stored_config(store, run_id: str) -> DictConfig:
    """The full resolved config a stored run used."""
    return OmegaConf.create(store.run(run_id)["config_yaml"])


def study_run(store, ref) -> str:
    """The study a `study=<run_id|latest>` names; `latest`: the newest optimize run."""
    if ref in (None, ""):
        raise ConfigError("study: missing; give study=<run_id> or study=latest (the stored "
                          "optimize run whose picks to analyse)")
    run_id = str(ref) if str(ref) != "latest" else store.latest_run(mode="optimize")
    if run_id is None:
        raise ConfigError("study=latest: no optimize run stored")
    mode = store.run(run_id)["mode"]
    if mode != "optimize":
        raise ConfigError(f"study={ref}: a {mode} run; give an optimize run")
    return run_id


def load_picks(store, run_id: str, max_rank: int) -> pd.DataFrame:
    """The distinct designs the run's rules picked (rank <= max_rank): design_id, `rules`
    (e.g. 'knee, topsis'), the aliases and every varied parameter of params_json."""
    rows = store.selections(run_id, max_rank)
    if rows.empty:
        raise NoPicks(f"study={run_id}: no picks stored (run its decision rules first: "
                      f"evpipe-report run={run_id})")
    rows["label"] = [r if k == 1 else f"{r} #{k}" for r, k in zip(rows["rule"], rows["rank"],
                                                                    strict=True)]
    rules = rows.groupby("design_id", sort=True)["label"].agg(", ".join)
    picks = designs_wide(store, rules.index, metrics=False).set_index("design_id")
    params = [c for c in picks.columns if "." in c]
    return picks[[*ALIASES, *params]].assign(rules=rules).reset_index()


def analysis_config(source: DictConfig, mode: str, **sections) -> DictConfig:
    """The source run's config with `mode` and the given sections replaced (a new object)."""
    cfg = OmegaConf.create(OmegaConf.to_container(source, resolve=True))
    OmegaConf.set_struct(cfg, False)
    cfg.mode = mode
    for key, value in sections.items():
        cfg[key] = value
    return cfg


def judged_constraints(cfg: DictConfig) -> list[Constraint]:
    """The constraints a run judged its designs by (its config's problem)."""
    return list(Problem.from_cfg(cfg).constraint_specs)


def margins(frame: pd.DataFrame, constraints: list[Constraint], ids: list[str]) -> pd.DataFrame:
    """Long table per row of `frame` (its `ids` columns) and constraint: margin (the constraint's
    unit, < 0 violated) and normalised margin (margin / span, as the optimiser scores it); NaN
    where the row has no value."""
    parts = []
    for c in constraints:
        value = frame[c.key].astype(float)
        inside = [value - c.low] if c.low is not None else []
        inside += [c.high - value] if c.high is not None else []
        margin = np.minimum.reduce([x.to_numpy() for x in inside])
        parts.append(frame[ids].assign(
            constraint=c.key, margin=margin, normalised=margin / c.span))
    return pd.concat(parts, ignore_index=True)


def latest_run(store, study_id: str, analysis: str) -> str | None:
    """The newest run of an analysis linked to the study's picks (None if there is none)."""
    links = store.pick_evaluations(study_id, analysis)
    return None if links.empty else str(links["run_id"].max())


def designs_wide(store, design_ids, metrics: bool = True) -> pd.DataFrame:
    """Stored designs by id, in id order: their designs columns, the varied parameters of
    params_json, and (with `metrics`) one `<scenario>.<metric>` column per stored metric."""
    designs = store.designs(design_ids=design_ids).reset_index(drop=True)
    params = pd.DataFrame([json.loads(p or "{}") for p in designs["params_json"]],
                          index=designs.index)
    out = pd.concat([designs, params], axis=1)
    if metrics:
        long = store.metrics_for(designs["design_id"])
        wide = (long.assign(key=long["scenario"] + "." + long["metric"])
                .pivot(index="design_id", columns="key", values="value"))
        out = out.merge(wide.rename_axis(columns=None).reset_index(), on="design_id", how="left")
    out["feasible"] = out["feasible"].astype("boolean")
    return out
