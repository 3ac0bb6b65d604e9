"""Reuse of stored designs: as design points by id, and exported as a standalone config option.

`design.points=[{design_id: 794}]` takes design 794's variables (ns, np, emf, rg and every varied
parameter of its params_json) from the results store, of any run; other keys of the point
override them (`{design_id: 794, rg: 6.5}`). The model is the current config's.

`export_design(store, 794)` writes `conf/design/design_794.yaml`: a `# @package _global_` option
holding the design as its only point plus every simulation section of its run's config (vehicle,
cell, battery, inverter, motor, transmission, controller, scenario, performance, sim) and the
run's problem, each replacing the group's option as a whole. `evpipe design=design_794`
then simulates exactly what the run simulated and reproduces its stored metrics; before writing,
the export checks that the file's model_hash equals the stored design's.
"""

from __future__ import annotations

import json
import logging
import textwrap
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf
from tabulate import tabulate

import evpipe
from evpipe.config import CONF_DIR
from evpipe.contract import ALIASES
from evpipe.errors import ConfigError, StoreError

log = logging.getLogger(__name__)

#: the sections an exported design carries: everything the simulation reads, and the problem
#: that judges the design's feasibility
SECTIONS = ("vehicle", "cell", "battery", "inverter", "motor", "transmission", "controller",
            "scenario", "performance", "sim", "problem")


def stored_point(store, design_id) -> dict:
    """A stored design as a design point: label, the aliases and its varied parameters."""
    if isinstance(design_id, bool) or not isinstance(design_id, int):
        raise ConfigError(f"design_id={design_id!r}: must be an integer design_id of the store")
    row = store.design(design_id)
    return {"label": f"design_{design_id}", **{a: row[a] for a in ALIASES},
            **json.loads(row["params_json"] or "{}")}


def resolve_points(points: list[dict], store, cfg: DictConfig) -> list[dict]:
    """Design points with every `{design_id: N}` replaced by the stored design (its other keys
    override), all with the same columns (a column a point lacks: the config's value)."""
    out = []
    for i, point in enumerate(points):
        point = dict(point)
        if "design_id" in point:
            try:
                point = {**stored_point(store, point.pop("design_id")), **point}
            except (ConfigError, StoreError) as exc:
                raise ConfigError(f"design.points[{i}]: {exc}") from None
        out.append(point)
    columns = list(dict.fromkeys(k for p in out for k in p if k != "label"))
    for point in out:
        for column in columns:
            if column not in point:
                point[column] = OmegaConf.select(cfg, ALIASES.get(column, column))
    return out


def export_design(store, design_id: int, name: str | None = None,
                  conf_dir: Path | None = None, force: bool = False) -> Path:
    """Write design `design_id` with its run's config as `<conf_dir>/design/<name>.yaml`."""
    point = stored_point(store, design_id)
    name = name or point["label"]
    if not name.isidentifier():
        raise ConfigError(f"name={name!r}: must be an option name such as design_{design_id}")
    row = store.design(design_id)
    source = OmegaConf.create(store.run(row["run_id"])["config_yaml"])
    body = {section: OmegaConf.to_container(source[section], resolve=True)
            for section in SECTIONS if section in source}
    body["design"] = {"points": [{**point, "label": name}]}
    text = _header(row, store.metrics_for([design_id]), source, name) + OmegaConf.to_yaml(
        OmegaConf.create({"defaults": [{f"override /{s}": None} for s in SECTIONS if s in body],
                          **body}))
    path = Path(conf_dir or CONF_DIR) / "design" / f"{name}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    found = model_hash_of(path, [k for k in point if k != "label"])
    if found != row["model_hash"] and not force:
        path.unlink()
        raise ConfigError(
            f"design_id={design_id}: the exported config simulates another model (model_hash "
            f"{found}, stored {row['model_hash']}): the simulation code changed since run "
            f"{row['run_id']}, so its metrics would not be reproduced; force=true writes it anyway")
    log.info("exported design %d of run %s to %s", design_id, row["run_id"], path)
    return path


def model_hash_of(path: Path, variables: list[str]) -> str:
    """The model_hash of the root config with the option at `path` selected."""
    root = path.parent.parent
    with initialize_config_dir(config_dir=str(root.resolve()), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"design={path.stem}"])
    return evpipe.model_hash(cfg, list(dict.fromkeys([*ALIASES, *variables])))


def _header(row: dict, metrics, source: DictConfig, name: str) -> str:
    """Comment lines: where the design comes from, how to use it, its stored metrics."""
    design_id, run_id = int(row["design_id"]), row["run_id"]
    table = tabulate(metrics[["scenario", "metric", "value"]], headers="keys", showindex=False,
                     floatfmt=".6g")
    text = (f"Design {design_id} of run {run_id} (experiment {source.get('name')}), exported by "
            f"`evpipe-export design_id={design_id}`: generated, do not edit. "
            f"`evpipe design={name} db.cache=false` simulates it again and reproduces "
            f"its stored metrics (model_hash {row['model_hash']}).")
    lines = ["@package _global_", *textwrap.wrap(text, 96), "Stored metrics:",
             *table.splitlines()]
    return "".join(f"# {line}\n" for line in lines)
