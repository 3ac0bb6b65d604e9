"""FASTSim 3 battery-electric vehicle (YAML) -> evpipe configs, field by field.

Every field of the source is accounted for: mapped to an evpipe key, recorded in the generated
header, or listed as unsupported (printed and in the header); run-time state is ignored. The
mapping and FASTSim's equations behind it: docs/real_vehicles.md. No FASTSim import is needed.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evpipe.errors import ConfigError

#: FASTSim 3.1.0 constants that are not vehicle fields (docs/real_vehicles.md, "FASTSim's step").
GRAVITY_MPS2 = 9.8
AIR_DENSITY_KG_M3 = 1.172848  # Air::get_density() at FASTSim's standard state, used for drag
#: Battery temperature at which a temperature-dependent efficiency is read (FASTSim's default
#: initial battery temperature, 295.15 K), unless the file's thermal state gives another.
BATTERY_TEMPERATURE_C = 22.0
#: Subtrees that hold run-time state, never parameters.
STATE_KEYS = {"state", "history", "save_interval"}
#: Header-only metadata.
METADATA = ("name", "min_fastsim_version", "doc", "year", "make", "model", "trim")
RES, EM = "pt_type.BEV.res", "pt_type.BEV.em"
#: The keys written per group, in file order (the schema of docs/real_vehicles.md).
SCHEMA = {
    "vehicle": ("mass_kg", "frontal_area_m2", "drag_coefficient", "rolling_coefficient",
                "air_density_kg_m3", "gravity_mps2", "aux_power_w", "wheel_inertia_kg_m2",
                "wheel_count", "traction_accel_max_mps2"),
    "motor": ("kind", "power_max_w", "torque_max_nm", "speed_max_rad_s", "inertia_kg_m2",
              "efficiency_power_fraction_points", "efficiency_values",
              "efficiency_interpolation"),
    "battery": ("kind", "energy_capacity_kwh", "soc_init", "soc_min", "soc_max",
                "power_discharge_max_w", "power_charge_max_w", "efficiency",
                "efficiency_c_rate_points_per_h", "efficiency_soc_points", "efficiency_table",
                "specific_energy_wh_per_kg"),
    "transmission": ("efficiency", "wheel_radius_m"),
}
GROUPS = tuple(SCHEMA)
#: evpipe key <- FASTSim field, one number each (the other keys need a rule, below).
DIRECT = {
    "vehicle": {"frontal_area_m2": "chassis.frontal_area_square_meters",
                "drag_coefficient": "chassis.drag_coef",
                "rolling_coefficient": "chassis.wheel_rr_coef",
                "aux_power_w": "pwr_aux_base_watts",
                "wheel_inertia_kg_m2": "chassis.wheel_inertia_kilogram_square_meters",
                "wheel_count": "chassis.num_wheels"},
    "battery": {"soc_init": f"{RES}.max_soc", "soc_min": f"{RES}.min_soc",
                "soc_max": f"{RES}.max_soc", "power_discharge_max_w": f"{RES}.pwr_out_max_watts",
                "power_charge_max_w": f"{RES}.pwr_out_max_watts"},
    "motor": {"power_max_w": f"{EM}.pwr_out_max_watts"},
}
REGEN_RULES = ("fastsim", "mirror")
LICENCE = ("FASTSim: Copyright 2020 Alliance for Energy Innovation, LLC; Apache License 2.0 "
           "(evpipe/vehicles/licenses/).")


@dataclass
class Imported:
    """One translated vehicle: a config per group, the source notes and what was not taken."""

    name: str
    title: str
    source: str
    configs: dict[str, dict[str, Any]]
    origins: dict[str, dict[str, str]]  # group -> key -> FASTSim field (or formula) it came from
    unsupported: list[str] = field(default_factory=list)
    approximated: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


class _Fields:
    """Read a nested FASTSim mapping by dotted path, remembering what was read."""

    def __init__(self, data: Mapping):
        self.data = data
        self.used: set[str] = set()

    def get(self, path: str, default: Any = ConfigError) -> Any:
        node: Any = self.data
        for part in path.split("."):
            if not isinstance(node, Mapping) or part not in node:
                if default is ConfigError:
                    raise ConfigError(f"FASTSim field {path}: missing; the file is not a FASTSim "
                                      "3 vehicle")
                return default
            node = node[part]
        self.used.add(path)
        return _none(node)

    def leftovers(self) -> Iterator[tuple[str, Any]]:
        """Leaves that carry a value and were neither read nor state."""
        yield from _leaves(self.data, "", self.used)


def _none(value: Any) -> Any:
    """FASTSim writes absent options as ~ or the string None."""
    return None if value in (None, "None") else value


def _leaves(node: Any, prefix: str, used: set[str]) -> Iterator[tuple[str, Any]]:
    if prefix in used:
        return
    if isinstance(node, Mapping) and node:
        for key, value in node.items():
            if key not in STATE_KEYS:
                yield from _leaves(value, f"{prefix}.{key}" if prefix else str(key), used)
    elif _none(node) is not None:
        yield prefix, node


def _array(node: Any, path: str) -> np.ndarray:
    """A FASTSim array: a plain (nested) list or the {v, dim, data} form of newer files."""
    if isinstance(node, Mapping) and "data" in node and "dim" in node:
        return np.asarray(node["data"], float).reshape(node["dim"])
    try:
        return np.asarray(node, float)
    except (TypeError, ValueError):
        raise ConfigError(f"FASTSim field {path}: not a numeric array") from None


def _interp_1d(fields: _Fields, path: str) -> tuple[np.ndarray, np.ndarray, str]:
    """Grid, values and evpipe interpolation name of a FASTSim 1-D interpolator."""
    data = fields.get(f"{path}.data")
    grid = data.get("grid")
    grid = grid[0] if isinstance(grid, list) and len(grid) == 1 else grid
    x, y = _array(grid, f"{path}.data.grid"), _array(data.get("values"), f"{path}.data.values")
    if x.ndim != 1 or x.shape != y.shape or x.size < 2:
        raise ConfigError(f"FASTSim field {path}: a 1-D table with one value per grid point and "
                          f"at least 2 points is required, found grid {x.shape}, values {y.shape}")
    strategy = fields.get(f"{path}.strategy")
    fields.get(f"{path}.extrapolate", None)
    if strategy == "Linear":
        return x, y, "linear"
    if strategy == {"Step": "Lower"}:
        return x, y, "previous"
    raise ConfigError(f"FASTSim field {path}.strategy={strategy!r}: allowed: Linear, Step: Lower")


def slug(name: str) -> str:
    """A config name from a vehicle name: lower case, words joined by underscores."""
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def translate(data: Mapping, source: str, name: str | None = None,
              regen: str = "fastsim") -> Imported:
    """Translate a parsed FASTSim 3 vehicle into evpipe's vehicle, motor, battery, transmission.

    `regen="fastsim"` writes FASTSim 3.1.0's rule (regeneration at the efficiency of zero output
    power) as an explicit signed axis; "mirror" keeps the [0, 1] axis, mirrored by evpipe.
    """
    if regen not in REGEN_RULES:
        raise ConfigError(f"regen={regen!r}: allowed: {', '.join(REGEN_RULES)}")
    fields = _Fields(data)
    kind = fields.get("pt_type")
    if not isinstance(kind, Mapping) or list(kind) != ["BEV"]:
        found = ", ".join(kind) if isinstance(kind, Mapping) else repr(kind)
        raise ConfigError(f"FASTSim field pt_type: {found}; only battery-electric vehicles (BEV) "
                          "can be imported")
    fields.used.add("pt_type.BEV.res.thrml")  # reported below, with the other thermal models
    title = str(fields.get("name"))
    fmt = fields.get("min_fastsim_version", None)
    source += f" (min_fastsim_version {fmt})" if fmt else ""
    out = Imported(name or slug(title), title, source, {g: {} for g in GROUPS},
                   {g: {} for g in GROUPS})
    for group, keys in DIRECT.items():
        for key, path in keys.items():
            value = fields.get(path)
            _put(out, group, key, int(value) if key == "wheel_count" else float(value), path)
    battery_mass_kg = _battery(fields, out)
    _vehicle(fields, out, battery_mass_kg)
    _motor(fields, out, regen)
    _transmission(fields, out)
    _metadata(fields, out)
    _thermal(fields, out)
    out.unsupported += [f"{path} = {_short(value)}: not an evpipe parameter"
                        for path, value in fields.leftovers()]
    out.configs = {g: {k: out.configs[g][k] for k in SCHEMA[g] if k in out.configs[g]}
                   for g in GROUPS}
    return out


def _put(out: Imported, group: str, key: str, value: Any, origin: str) -> None:
    out.configs[group][key] = value
    out.origins[group][key] = origin


def _battery(fields: _Fields, out: Imported) -> float | None:
    """The energy-store battery; returns its mass when the file gives one."""
    energy_j = float(fields.get(f"{RES}.energy_capacity_joules"))
    _put(out, "battery", "kind", "energy", "FASTSim ReversibleEnergyStorage")
    _put(out, "battery", "energy_capacity_kwh", energy_j / 3.6e6, f"{RES}.energy_capacity_joules")
    out.origins["battery"]["soc_init"] += " (run() starts a BEV there)"
    _battery_efficiency(fields, out)
    mass = fields.get(f"{RES}.mass_kilograms", None)
    specific = fields.get(f"{RES}.specific_energy_joules_per_kilogram", None)
    mass = mass if mass is not None else (energy_j / specific if specific else None)
    _put(out, "battery", "specific_energy_wh_per_kg",
         None if mass is None else energy_j / 3600.0 / mass,
         f"{RES}.mass_kilograms or specific_energy_joules_per_kilogram (null: in vehicle mass)")
    return mass


#: FASTSim 3.1.0's battery efficiency forms with a table, and the same form without temperature.
BATTERY_TABLES = {"CRate": "CRate", "CRateSOC": "CRateSOC", "CRateTemperature": "CRate",
                  "CRateSOCTemperature": "CRateSOC"}


def temperature_slice(eff: Mapping, temp_c: float) -> dict:
    """A FASTSim battery efficiency with its temperature axis (the last) read at temp_c."""
    form, spec = next(iter(eff.items()))
    grid = [_array(g, f"eff_interp.{form}.data.grid") for g in spec["data"]["grid"]]
    table = _array(spec["data"]["values"], f"eff_interp.{form}.data.values")
    table = np.apply_along_axis(lambda col: np.interp(temp_c, grid[-1], col), -1, table)
    return {BATTERY_TABLES[form]: {**spec, "data": {"grid": [g.tolist() for g in grid[:-1]],
                                                     "values": table.tolist()}}}


def _battery_efficiency(fields: _Fields, out: Imported) -> None:
    """Constant, C-rate or C-rate x SoC efficiency; temperature axes read at one temperature."""
    path = f"{RES}.eff_interp"
    eff = fields.get(path)
    form, spec = next(iter(eff.items())) if isinstance(eff, Mapping) else ("Constant", eff)
    if form == "Constant":
        _put(out, "battery", "efficiency", float(spec), f"{path}.Constant")
        return
    if form not in BATTERY_TABLES:
        raise ConfigError(f"FASTSim field {path}: {form}; allowed: Constant, "
                          f"{', '.join(BATTERY_TABLES)}")
    fields.used.add(path)
    origin = f"{path}.{form}"
    if form != BATTERY_TABLES[form]:
        temp_c = _battery_temperature_c(fields)
        (form, spec), = temperature_slice(eff, temp_c).items()
        origin = f"{origin} at {temp_c:g} degC"
        out.approximated.append(f"{path}: {origin.rsplit('.', 1)[1]} (FASTSim's thermal model "
                                "lets the battery temperature vary)")
    grid = [_array(g, f"{path}.{form}.data.grid") for g in spec["data"]["grid"]]
    _put(out, "battery", "efficiency", None, f"{origin}: a table")
    _put(out, "battery", "efficiency_c_rate_points_per_h", grid[0].tolist(),
         f"{origin}, grid 0 (P_terminal [W] / capacity [Wh])")
    if len(grid) == 2:
        _put(out, "battery", "efficiency_soc_points", grid[1].tolist(), f"{origin}, grid 1")
    _put(out, "battery", "efficiency_table", _array(spec["data"]["values"], path).tolist(),
         f"{origin}, values")
    if spec.get("extrapolate") not in ("Clamp", None):
        out.notes.append(f"{path}.extrapolate={spec['extrapolate']}: evpipe clamps at the ends")


def _battery_temperature_c(fields: _Fields) -> float:
    kelvin = fields.get("pt_type.BEV.res.thrml.RESLumpedThermal.state.temperature_kelvin", None)
    return BATTERY_TEMPERATURE_C if kelvin is None else round(float(kelvin) - 273.15, 2)


def _vehicle(fields: _Fields, out: Imported, battery_mass_kg: float | None) -> None:
    total, origin = fields.get("mass_kilograms", None), "mass_kilograms"
    if total is None:
        total, origin = _derived_mass(fields, battery_mass_kg), "glider + cargo + components"
    if battery_mass_kg:
        origin += " minus the battery mass (evpipe adds it back)"
    _put(out, "vehicle", "mass_kg", float(total) - (battery_mass_kg or 0.0), origin)
    _put(out, "vehicle", "air_density_kg_m3", AIR_DENSITY_KG_M3, "FASTSim 3.1.0 drag density")
    _put(out, "vehicle", "gravity_mps2", GRAVITY_MPS2, "FASTSim 3.1.0 constant")
    out.origins["vehicle"]["wheel_inertia_kg_m2"] += " (per wheel)"
    _put(out, "vehicle", "traction_accel_max_mps2", _traction_accel(fields),
         "grip limit mu f g / (1 + s h mu / L) from chassis wheel_fric_coef, "
         "drive_axle_weight_frac, cg_height_meters, wheel_base_meters, drive_type")
    for key in ("mass_kilograms", "glider_mass_kilograms", "cargo_mass_kilograms"):
        value = fields.get(f"chassis.{key}", None)
        if value is not None:
            out.notes.append(f"chassis.{key} = {value:g} (not used: the vehicle mass applies)")


def _derived_mass(fields: _Fields, battery_mass_kg: float | None) -> float:
    parts = [fields.get(p, None) for p in ("chassis.glider_mass_kilograms",
                                            "chassis.cargo_mass_kilograms",
                                            "pt_type.BEV.em.mass_kilograms",
                                            "pt_type.BEV.transmission.mass_kilograms")]
    if any(p is None for p in parts) or battery_mass_kg is None:
        raise ConfigError("FASTSim field mass_kilograms: not set, and the glider, cargo, battery, "
                          "motor and transmission masses are not all given")
    return float(sum(parts)) + battery_mass_kg


def _traction_accel(fields: _Fields) -> float:
    """FASTSim's grip limit on acceleration (weight transfer by drive type)."""
    c = "chassis"
    mu = float(fields.get(f"{c}.wheel_fric_coef"))
    frac = float(fields.get(f"{c}.drive_axle_weight_frac"))
    h_m, wheelbase_m = abs(float(fields.get(f"{c}.cg_height_meters"))), float(
        fields.get(f"{c}.wheel_base_meters"))
    drive = fields.get(f"{c}.drive_type")
    sign = {"FWD": 1.0, "RWD": -1.0, "AWD": 0.0, "4WD": 0.0, "FourWD": 0.0}.get(drive)
    if sign is None:
        raise ConfigError(f"FASTSim field chassis.drive_type={drive!r}: allowed: FWD, RWD, AWD, "
                          "4WD")
    return mu * frac * GRAVITY_MPS2 / (1.0 + sign * h_m * mu / wheelbase_m)


def _motor(fields: _Fields, out: Imported, regen: str) -> None:
    em = EM
    x, eff, interpolation = _interp_1d(fields, f"{em}.eff_interp_achieved")
    fields.used.add(f"{em}.eff_interp_at_max_input")  # FASTSim derives it from the table above
    if x[0] >= 0.0 and regen == "fastsim":
        x, eff = np.r_[-1.0, x], np.r_[eff[0], eff]
        out.notes.append(f"{em}: regeneration at the efficiency of zero output power "
                         f"({eff[0]:g}), FASTSim 3.1.0's rule, written as the axis from -1")
    _put(out, "motor", "kind", "efficiency_map", "FASTSim ElectricMachine (motor + inverter)")
    out.origins["motor"]["power_max_w"] += " (both directions)"
    _put(out, "motor", "torque_max_nm", None, "not in FASTSim: power-limited only")
    _put(out, "motor", "speed_max_rad_s", None, "not in FASTSim: no speed limit")
    _put(out, "motor", "inertia_kg_m2", 0.0, "not in FASTSim")
    _put(out, "motor", "efficiency_power_fraction_points", x.tolist(),
         f"{em}.eff_interp_achieved.data.grid (shaft power / power_max_w)")
    _put(out, "motor", "efficiency_values", eff.tolist(), f"{em}.eff_interp_achieved.data.values")
    _put(out, "motor", "efficiency_interpolation", interpolation,
         f"{em}.eff_interp_achieved.strategy")
    for key in ("mass_kilograms", "specific_pwr_watts_per_kilogram"):
        fields.get(f"{em}.{key}", None)


def _transmission(fields: _Fields, out: Imported) -> None:
    path = "pt_type.BEV.transmission.eff_interp"
    eff = fields.get(path)
    if isinstance(eff, Mapping):
        raise ConfigError(f"FASTSim field {path}: only a constant efficiency can be imported")
    _put(out, "transmission", "efficiency", float(eff), f"{path} (both directions)")
    _put(out, "transmission", "wheel_radius_m", _wheel_radius_m(fields),
         "chassis.wheel_radius_meters")
    fields.get("pt_type.BEV.transmission.mass_kilograms", None)
    fields.get("pt_type.BEV.mass_kilograms", None)


def _wheel_radius_m(fields: _Fields) -> float:
    radius = fields.get("chassis.wheel_radius_meters", None)
    code = fields.get("chassis.tire_code", None)
    if radius is not None:
        return float(radius)
    match = re.fullmatch(r"[A-Z]*(\d+)/(\d+)[A-Z]*R(\d+)", str(code or ""))
    if match is None:
        raise ConfigError(f"FASTSim field chassis.wheel_radius_meters: missing, and tire_code="
                          f"{code!r} is not of the form 205/55R16")
    width_mm, aspect, rim_in = (float(g) for g in match.groups())
    return rim_in * 0.0254 / 2.0 + width_mm * aspect / 100.0 / 1000.0


def _metadata(fields: _Fields, out: Imported) -> None:
    for key in METADATA:
        value = fields.get(key, None)
        if value is not None and key not in ("name", "min_fastsim_version"):
            out.notes.append(f"{key} = {value}")


def _thermal(fields: _Fields, out: Imported) -> None:
    """Cabin, HVAC and battery thermal models: evpipe has none; each present one is listed."""
    models = {"cabin": "cabin thermal model", "hvac": "HVAC (its aux power is not added)",
              "pt_type.BEV.res.thrml": "battery thermal model"}
    for path, what in models.items():
        value = fields.get(path, None)
        fields.used.add(path)
        if isinstance(value, Mapping):
            out.unsupported.append(f"{path} = {', '.join(value)}: {what}, not simulated")


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
