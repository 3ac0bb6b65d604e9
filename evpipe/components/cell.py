"""The A123 AMP20 lithium-iron-phosphate pouch cell (the paper's battery element)."""

from dataclasses import dataclass, field

from evpipe.components.base import ConfigError, param

# Open-circuit voltage of one cell against state of charge. The paper gives no table; this is a
# representative LiFePO4 curve (steep below 10 % SoC, the 3.2-3.35 V plateau, a rise above 90 %),
# the shape of published graphite/LFP OCV measurements, with its plateau centred on the AMP20's
# 3.3 V nominal voltage. It is an assumption, not datasheet data.
LFP_SOC = (0.0, 0.02, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 0.95, 0.98, 1.0)
LFP_OCV_V = (2.50, 2.90, 3.10, 3.20, 3.25, 3.27, 3.285, 3.295, 3.305, 3.315, 3.33, 3.345, 3.37,
             3.42, 3.60)


@dataclass(frozen=True)
class Cell:
    """One cell: capacity, mass, voltage window, current limits and its OCV table."""

    capacity_ah: float = param(20.0, 0.1, 500.0, "Ah", "rated capacity C_0 (paper: 20 Ah)")
    mass_kg: float = param(0.496, 0.001, 50.0, "kg", "cell mass (datasheet: 0.496 kg)")
    voltage_nominal_v: float = param(3.3, 1.0, 5.0, "V", "nominal voltage")
    voltage_max_v: float = param(3.65, 1.0, 5.0, "V", "charge cut-off voltage")
    voltage_min_v: float = param(2.5, 0.5, 5.0, "V", "discharge cut-off voltage")
    current_max_a: float = param(47.0, 0.1, 2000.0, "A", "per-cell discharge current limit I_max")
    charge_current_max_a: float = param(47.0, 0.0, 2000.0, "A", "per-cell charge (regen) limit")
    soc_points: tuple = field(default=LFP_SOC)
    ocv_v: tuple = field(default=LFP_OCV_V)

    def check(self, section: str) -> None:
        """The OCV table: a strictly increasing SoC grid over [0, 1], one voltage each."""
        soc, ocv = list(self.soc_points), list(self.ocv_v)
        if len(soc) < 2 or len(soc) != len(ocv):
            raise ConfigError(f"{section}.ocv_v: needs one voltage per soc_points entry (>= 2)")
        rising = all(b > a for a, b in zip(soc, soc[1:], strict=False))
        if soc[0] != 0.0 or soc[-1] != 1.0 or not rising:
            raise ConfigError(f"{section}.soc_points={soc}: must rise strictly from 0.0 to 1.0")
        if any(not 0.5 <= v <= 5.0 for v in ocv):
            raise ConfigError(f"{section}.ocv_v: every voltage must be in [0.5, 5] V")
