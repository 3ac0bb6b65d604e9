"""From a composed config and a table of designs to the kernel's parameter matrix."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from evpipe.components import COMPONENTS, ConfigError, build_component
from evpipe.components.base import check_value, numeric_fields
from evpipe.components.battery import UNUSED, energy_store_pack
from evpipe.components.motor import MOTOR_KINDS, PMSM_ONLY
from evpipe.contract import ALIASES
from evpipe.sim.layout import PARAMS, P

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
    def energy_store(self) -> bool:
        return self.parts["battery"].kind == "energy"

    @property
    def ocv_table(self) -> tuple[np.ndarray, np.ndarray]:
        """The cell's OCV table; 1 V flat for an energy store (`energy_store_pack`)."""
        if self.energy_store:
            return np.array([0.0, 1.0]), np.array([1.0, 1.0])
        cell = self.parts["cell"]
        return np.asarray(cell.soc_points, float), np.asarray(cell.ocv_v, float)

    @property
    def tables(self) -> np.ndarray:
        """The batch tables (`step.TAB_*`): the motor's drive and regeneration efficiency maps,
        the battery's efficiency factor against C-rate."""
        return np.concatenate([self.parts["motor"].map_tables(),
                               self.parts["battery"].efficiency_curve()[None]])

    @property
    def tabled(self) -> bool:
        """Whether the kernels look the tables up (an efficiency map or a C-rate table)."""
        return self.parts["motor"].kind == "efficiency_map" \
            or bool(self.parts["battery"].efficiency_table)

    @property
    def unused(self) -> set[str]:
        """Parameter paths this configuration does not simulate (a design may not vary them)."""
        found = {f"battery.{k}" for k in UNUSED[self.parts["battery"].kind]}
        if self.energy_store:
            found |= {f"cell.{f.name}" for f in numeric_fields(COMPONENTS["cell"])}
        if self.parts["motor"].kind == "efficiency_map":
            found |= {f"motor.{k}" for k in PMSM_ONLY} | {"inverter.modulation_max"}
        return found

    def refuse_unused(self, key: str, path: str) -> None:
        """A one-line error when `key` sets `path`, a parameter this configuration does not
        simulate."""
        if path in self.unused:
            battery, motor = self.parts["battery"].kind, self.parts["motor"].kind
            raise ConfigError(f"{key}: {path} is not simulated with battery.kind={battery}, "
                              f"motor.kind={motor}; use design=as_configured for the car as "
                              "configured, or its own parameters")

    def value(self, path: str) -> float:
        """The configured value of the parameter at `path` (`section.field`)."""
        section, field = path.split(".")
        return getattr(self.parts[section], field)

    def base_vector(self) -> np.ndarray:
        return np.array([self.value(k) for k in PARAMS], dtype=float)


def build_model(cfg: DictConfig) -> Model:
    """Validate every component section of the config (one-line errors)."""
    parts = {}
    for section, cls in COMPONENTS.items():
        values = OmegaConf.to_container(cfg[section], resolve=True)
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
        parts[section] = build_component(cls, section, values)
    _check_combination(parts)
    return Model(parts)


def _check_combination(parts: Mapping[str, object]) -> None:
    """What no single component can check: the torque bound at standstill, abc on cells."""
    motor, vehicle = parts["motor"], parts["vehicle"]
    if not np.isfinite(motor.torque_max_nm) and not np.isfinite(vehicle.traction_accel_max_mps2):
        raise ConfigError("motor.torque_max_nm=null: without a torque limit the grip limit "
                          "vehicle.traction_accel_max_mps2 must bound the torque at standstill")
    if motor.kind == "pmsm_abc" and parts["battery"].kind != "cells":
        raise ConfigError("motor.kind=pmsm_abc: simulated on a cell pack only "
                          f"(battery.kind=cells, not {parts['battery'].kind})")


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
        model.refuse_unused(f"design variable {column!r}", path)
        meta = _FIELD_META[path]
        values = designs[column].to_numpy()
        for row in _suspect_rows(values, meta):  # check_value gives the one-line message
            check_value(f"design[{row}].{column}", _plain(values[row]), meta)
        matrix[:, PARAMS.index(path)] = values.astype(float)
    if model.energy_store:
        _as_pack(matrix)
    return matrix


def _as_pack(matrix: np.ndarray) -> None:
    """Write an energy store's rows as the pack the kernels simulate (`energy_store_pack`); its
    mass joins the vehicle's."""
    voltage = matrix[:, P.battery_voltage_nominal_v]
    ah, i_dis, i_chg, cell_kg, pack_kg = energy_store_pack(
        matrix[:, P.battery_energy_capacity_kwh], voltage,
        matrix[:, P.battery_power_discharge_max_w], matrix[:, P.battery_power_charge_max_w],
        matrix[:, P.battery_specific_energy_wh_per_kg])
    matrix[:, P.battery_n_series], matrix[:, P.battery_n_parallel] = voltage, 1.0
    matrix[:, P.battery_internal_resistance_ohm] = 0.0
    matrix[:, P.cell_capacity_ah], matrix[:, P.cell_mass_kg] = ah, cell_kg
    matrix[:, P.cell_current_max_a], matrix[:, P.cell_charge_current_max_a] = i_dis, i_chg
    matrix[:, P.cell_voltage_min_v], matrix[:, P.cell_voltage_max_v] = 0.0, np.inf
    matrix[:, P.vehicle_mass_kg] += pack_kg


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
