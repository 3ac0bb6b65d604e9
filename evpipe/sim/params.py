"""From a composed config and a table of designs to the kernel's parameter matrix."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from evpipe.components import COMPONENTS, ConfigError, build_component
from evpipe.components.base import check_value, numeric_fields
from evpipe.components.motor import MOTOR_KINDS
from evpipe.contract import ALIASES
from evpipe.sim.layout import PARAMS

_FIELD_META = {
    f"{section}.{f.name}": f.metadata
    for section, cls in COMPONENTS.items()
    for f in numeric_fields(cls)
}


@dataclass(frozen=True)
class Model:
    """The validated components of one configuration (the base point of every design)."""

    parts: Mapping[str, object]

    @property
    def motor_kind(self) -> int:
        return MOTOR_KINDS[self.parts["motor"].kind]

    @property
    def ocv_table(self) -> tuple[np.ndarray, np.ndarray]:
        cell = self.parts["cell"]
        return np.asarray(cell.soc_points, float), np.asarray(cell.ocv_v, float)

    def base_vector(self) -> np.ndarray:
        return np.array([getattr(self.parts[k.split(".")[0]], k.split(".")[1]) for k in PARAMS],
                        dtype=float)


def build_model(cfg: DictConfig) -> Model:
    """Validate every component section of the config (one-line errors)."""
    parts = {}
    for section, cls in COMPONENTS.items():
        values = OmegaConf.to_container(cfg[section], resolve=True)
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
        parts[section] = build_component(cls, section, values)
    return Model(parts)


def canonical(name: str) -> str:
    """The config path of a design variable (alias or dotted path), or a one-line error."""
    path = ALIASES.get(name, name)
    if path not in _FIELD_META:
        raise ConfigError(
            f"design variable {name!r}: unknown; use {', '.join(ALIASES)} or a numeric parameter "
            f"path such as vehicle.mass_kg"
        )
    return path


def param_matrix(model: Model, designs: pd.DataFrame) -> np.ndarray:
    """One parameter row per design: the base config with the design's columns substituted."""
    matrix = np.tile(model.base_vector(), (len(designs), 1))
    for column in designs.columns:
        path = canonical(column)
        meta = _FIELD_META[path]
        values = designs[column].to_numpy()
        for row in _suspect_rows(values, meta):  # check_value gives the one-line message
            check_value(f"design[{row}].{column}", _plain(values[row]), meta)
        matrix[:, PARAMS.index(path)] = values.astype(float)
    return matrix


def _suspect_rows(values: np.ndarray, meta) -> np.ndarray:
    """Rows that may fail `check_value`: out of range, tested on the whole column at once;
    every row of a non-numeric column (booleans, strings, objects)."""
    if values.dtype.kind not in "iuf":
        return np.arange(len(values))
    x = values.astype(float)
    bad = ~np.isfinite(x) | (x < meta["low"]) | (x > meta["high"])
    if meta["integer"]:
        bad |= x != np.round(x)
    return np.flatnonzero(bad)


def _plain(value):
    """numpy scalars -> Python numbers, so range checks see ints as ints."""
    return value.item() if hasattr(value, "item") else value


__all__ = ["ALIASES", "ConfigError", "Model", "build_model", "canonical", "param_matrix"]
