"""The declared ranges of every setting that is not a component parameter, in one place.

Components declare their parameters with `param` (evpipe.components.base). The other settings
(the root keys, `db`, `evaluator`, `optimizer` and its operators) are declared here the same
way, one frozen dataclass per config section, plus three declarations for what is not a number:
`flag` (true/false), `choice` (one of a list) and `text` (a string, optionally null). A nested
section (`optimizer.crossover`) is a field declared with `section`. `build_settings` checks a
section with `build_component` (unknown keys, numeric ranges) and the non-numeric declarations,
so every bad value gets the same one-line message naming the key, the value and what is allowed.

`check_config(cfg)` validates all of them and the design points; the command line calls it
before it opens the database, so a rejected config leaves no run row behind. `setting` reads one
checked value where it is used, and `parameter_meta` gives the declared range of a design
variable (design points, the problem's bounds).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from omegaconf import DictConfig, OmegaConf

from evpipe.components import COMPONENTS
from evpipe.components.base import build_component, check_value, numeric_fields, param
from evpipe.contract import ALIASES, MODES
from evpipe.errors import ConfigError

MAX_SEED = 2**32 - 1  # numpy's seeds are 32-bit
MAX_COUNT = 1_000_000  # generations, population, grid batch, checkpoint cadence
MAX_CHUNK = 10_000_000  # designs per simulate call or dask task


def flag(default: bool, doc: str):
    """A true/false setting."""
    return dataclasses.field(default=default, metadata={"kind": "flag", "doc": doc})


def choice(default: str | None, allowed: tuple[str | None, ...], doc: str):
    """A setting that takes one of `allowed` (None: null)."""
    meta = {"kind": "choice", "allowed": tuple(allowed), "doc": doc}
    return dataclasses.field(default=default, metadata=meta)


def text(default: str | None, doc: str, optional: bool = False, what: str = "a non-empty string"):
    """A non-empty string (or null when `optional`); `what` says which in messages."""
    meta = {"kind": "text", "optional": optional, "what": what, "doc": doc}
    return dataclasses.field(default=default, metadata=meta)


def section(cls: type, doc: str):
    """A nested section of settings, declared by its own dataclass."""
    return dataclasses.field(default=None, metadata={"kind": "section", "cls": cls, "doc": doc})


def count(default: int, low: int, high: int, doc: str):
    """A whole number in [low, high]."""
    return param(default, low, high, "", doc, integer=True)


# sections ---------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Run:
    """The root keys of config.yaml."""

    name: str = text("default", "experiment name recorded in the database and output folders")
    mode: str = choice("simulate", MODES, "what the run does")
    seed: int = count(0, 0, MAX_SEED, "random seed of the optimiser and sampling")
    resume: str | None = text(None, "run_id (or latest) of an interrupted study", optional=True)
    report: bool = flag(True, "write a report at the end of a study")
    study: str | None = text(None, "run_id (or latest) whose picks an analysis mode re-evaluates",
                             optional=True)


@dataclasses.dataclass(frozen=True)
class Db:
    """The results database (conf/db)."""

    url: str = text("duckdb:///runs/evpipe.duckdb", "SQLAlchemy URL or DuckDB file path",
                    what="a DuckDB file path, duckdb:///<file> or postgresql+psycopg://...")
    cache: bool = flag(True, "reuse stored results of equal designs")
    lock_timeout_s: float = param(120.0, 0.0, 86400.0, "s", "longest wait for the file lock")


@dataclasses.dataclass(frozen=True)
class SerialEvaluator:
    kind: str = "serial"
    chunk_size: int = count(256, 1, MAX_CHUNK, "designs per evpipe.simulate call")


@dataclasses.dataclass(frozen=True)
class DaskEvaluator:
    kind: str = "dask"
    address: str | None = text(None, "scheduler address (null: a LocalCluster)", optional=True)
    n_workers: int = count(2, 1, 4096, "LocalCluster worker processes")
    chunk_size: int = count(256, 1, MAX_CHUNK, "most designs per task")
    timeout_s: float = param(60.0, 0.001, 86400.0, "s", "longest wait for the scheduler")


@dataclasses.dataclass(frozen=True)
class Crossover:
    """pymoo SBX keyword arguments."""

    prob: float = param(0.9, 0.0, 1.0, "", "probability that a pair of parents is crossed")
    eta: float = param(15.0, 0.0, 1000.0, "", "distribution index")
    prob_var: float = param(0.5, 0.0, 1.0, "", "probability that a variable is crossed")
    prob_exch: float = param(1.0, 0.0, 1.0, "", "probability of exchanging the children's values")
    prob_bin: float = param(0.5, 0.0, 1.0, "", "probability of the binary crossover")
    n_offsprings: int = count(2, 1, 2, "children per pair of parents")


@dataclasses.dataclass(frozen=True)
class Mutation:
    """pymoo polynomial mutation (PM) keyword arguments."""

    prob: float = param(1.0, 0.0, 1.0, "", "probability that a child is mutated")
    eta: float = param(20.0, 0.0, 1000.0, "", "distribution index")
    prob_var: float | None = param(None, 0.0, 1.0, "", "probability per variable (default 1/n_var)")
    at_least_once: bool = flag(False, "mutate at least one variable")


@dataclasses.dataclass(frozen=True)
class _Optimizer:
    """The keys of every optimizer kind."""

    kind: str = "nsga2"
    seed: int = count(0, 0, MAX_SEED, "random seed (${seed})")
    checkpoint_dir: str = text("runs/checkpoints", "folder of the run checkpoints")
    checkpoint_every: int = count(10, 1, MAX_COUNT, "generations between checkpoints")


@dataclasses.dataclass(frozen=True)
class _Evolutionary(_Optimizer):
    n_gen: int = count(100, 1, MAX_COUNT, "generations")
    crossover: Crossover = section(Crossover, "SBX crossover")
    mutation: Mutation = section(Mutation, "polynomial mutation")


@dataclasses.dataclass(frozen=True)
class Nsga2(_Evolutionary):
    pop_size: int = count(100, 2, MAX_COUNT, "population")
    eliminate_duplicates: bool = flag(True, "drop duplicate children")


@dataclasses.dataclass(frozen=True)
class Nsga3(Nsga2):
    n_partitions: int = count(6, 1, 100, "Das-Dennis partitions of the reference directions")


@dataclasses.dataclass(frozen=True)
class Ctaea(_Evolutionary):
    n_partitions: int = count(6, 1, 100, "Das-Dennis partitions of the reference directions")


@dataclasses.dataclass(frozen=True)
class RandomSearch(_Optimizer):
    pop_size: int = count(100, 2, MAX_COUNT, "designs per generation")
    n_gen: int = count(100, 1, MAX_COUNT, "generations")


@dataclasses.dataclass(frozen=True)
class Grid(_Optimizer):
    levels: Any = dataclasses.field(
        default=5, metadata={"kind": "levels", "doc": "levels per variable, or {name: levels}"}
    )
    batch_size: int = count(500, 1, MAX_CHUNK, "grid points per generation")


@dataclasses.dataclass(frozen=True)
class SpaceFilling(_Optimizer):
    """lhs and sobol (evpipe.optimize.qmc)."""

    n_samples: int = count(1000, 2, MAX_COUNT, "points of the design (sobol: a power of 2)")
    batch_size: int = count(500, 1, MAX_CHUNK, "points per generation")
    optimization: str | None = choice(None, (None, "random-cd", "lloyd"),
                                      "scipy.stats.qmc optimisation of the points")


@dataclasses.dataclass(frozen=True)
class Calibration:
    """The scalar settings of conf/calibration (its parameters and targets are checked by
    evpipe.calibrate against the components' ranges)."""

    max_evaluations: int = count(200, 1, 100_000, "least-squares function evaluations")
    diff_step: float = param(1e-3, 1e-9, 0.5, "", "finite-difference step, a fraction of the "
                             "parameter's bound range")


#: kind -> declared settings, for the sections selected by a `kind` key
EVALUATORS = {"serial": SerialEvaluator, "dask": DaskEvaluator}
OPTIMIZERS = {"nsga2": Nsga2, "nsga3": Nsga3, "ctaea": Ctaea, "random": RandomSearch, "grid": Grid,
              "lhs": SpaceFilling, "sobol": SpaceFilling}
LEVELS = {"low": 2, "high": 1000, "unit": "", "integer": True}
DESIGN_ID = {"low": 1, "high": 2**63 - 1, "unit": "", "integer": True}


# checking ---------------------------------------------------------------------------------------
def build_settings(cls, where: str, values):
    """An instance of the settings class `cls` from a config mapping, every value checked."""
    if not isinstance(values, Mapping):
        raise ConfigError(f"{where}={values!r}: must be a mapping of {_names(cls)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    checked = dict(values)
    for name, value in values.items():
        if name in fields:
            checked[name] = _check(f"{where}.{name}", value, fields[name].metadata)
    return build_component(cls, where, checked)


def _check(key: str, value, meta: Mapping):
    """A value of a field that is not a number (numbers are checked by build_component)."""
    kind = meta.get("kind")
    if kind == "flag" and not isinstance(value, bool):
        raise ConfigError(f"{key}={value!r}: must be true or false")
    if kind == "choice" and value not in meta["allowed"]:
        allowed = ", ".join("null" if a is None else a for a in meta["allowed"])
        raise ConfigError(f"{key}={value!r}: must be one of {allowed}")
    if kind == "text" and not (value is None and meta["optional"]):
        if not isinstance(value, str) or not value.strip():
            null = " (or null)" if meta["optional"] else ""
            raise ConfigError(f"{key}={value!r}: must be {meta['what']}{null}")
    if kind == "levels":
        items = value.items() if isinstance(value, Mapping) else [(None, value)]
        for name, n in items:
            check_value(key if name is None else f"{key}.{name}", n, LEVELS)
    if kind == "section":
        return build_settings(meta["cls"], key, value)
    return value


def _names(cls) -> str:
    return ", ".join(f.name for f in dataclasses.fields(cls))


def _by_kind(where: str, values, kinds: Mapping[str, type]):
    """A section whose `kind` selects its declared settings."""
    return build_settings(_kind(where, values, kinds), where, values)


def _kind(where: str, values, kinds: Mapping[str, type]) -> type:
    """The settings class that the section's `kind` selects (the registries' message)."""
    kind = values.get("kind") if isinstance(values, Mapping) else None
    if kind not in kinds:
        raise ConfigError(f"{where}.kind: unknown {kind!r}; allowed: {', '.join(kinds)}")
    return kinds[kind]


def setting(where: str, values: Mapping, name: str):
    """One declared setting of section `where` (optimizer, evaluator, calibration) read from its
    config `values`, checked (an int for whole numbers); the declared default when absent."""
    kinds = {"optimizer": OPTIMIZERS, "evaluator": EVALUATORS}.get(where)
    cls = _kind(where, values, kinds) if kinds else {"calibration": Calibration}[where]
    field = {f.name: f for f in dataclasses.fields(cls)}[name]
    return _value(f"{where}.{name}", values.get(name, field.default), field.metadata)


def _value(key: str, value, meta: Mapping):
    """A declared value, checked: a number in its range (an int for whole numbers) or `_check`."""
    if "low" not in meta:
        return _check(key, value, meta)
    number = check_value(key, value, meta)
    return int(number) if meta["integer"] else number


def parameter_meta(name: str) -> tuple[str, Mapping]:
    """The config path of a design variable (an alias or a dotted component path) and the
    declared range of that component parameter."""
    path = ALIASES.get(name, name)
    section_name, _, field_name = path.partition(".")
    cls = COMPONENTS.get(section_name)
    metas = {f.name: f.metadata for f in numeric_fields(cls)} if cls else {}
    if field_name not in metas:
        raise ConfigError(
            f"design variable {name!r}: unknown; use one of {', '.join(ALIASES)} or a numeric "
            "component parameter such as vehicle.mass_kg"
        )
    return path, metas[field_name]


def check_design_points(points) -> None:
    """Every value of every design point inside its parameter's declared range."""
    if not isinstance(points, list) or not points:
        raise ConfigError(f"design.points={points!r}: give a list of {{ns, np, emf, rg}} points")
    for i, point in enumerate(points):
        if not isinstance(point, Mapping):
            raise ConfigError(f"design.points[{i}]={point!r}: must be a mapping such as "
                              "{ns: 80, np: 5, emf: 1.0, rg: 6.0}")
        for name, value in point.items():
            if name == "design_id":  # a stored design (evpipe.analysis.reuse looks it up)
                check_value(f"design.points[{i}].design_id", value, DESIGN_ID)
            elif name != "label":
                check_value(f"design.points[{i}].{name}", value, parameter_meta(name)[1])


def _container(cfg: DictConfig, key: str):
    node = cfg.get(key)
    return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node


def check_run_keys(cfg: DictConfig) -> None:
    """The root keys (name, mode, seed, resume, report, study), named without a section."""
    for f in dataclasses.fields(Run):
        _value(f.name, cfg.get(f.name), f.metadata)


def check_config(cfg: DictConfig) -> None:
    """Validate every non-component setting of a composed config (one-line ConfigError)."""
    check_run_keys(cfg)
    build_settings(Db, "db", _container(cfg, "db"))
    _by_kind("evaluator", _container(cfg, "evaluator"), EVALUATORS)
    if cfg.get("mode") == "optimize":
        _by_kind("optimizer", _container(cfg, "optimizer"), OPTIMIZERS)
    if cfg.get("mode") in ("simulate", "calibrate"):
        check_design_points(_container(cfg.design, "points") if cfg.get("design") else None)
