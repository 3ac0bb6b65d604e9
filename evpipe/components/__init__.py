"""Vehicle components as plain, validated data (units in every field name).

Each module holds one component: its parameters (a dataclass whose fields carry unit, range and
doc) and, where it has physics, the scalar numba functions the kernel composes.
"""

from evpipe.components.base import ConfigError, build_component
from evpipe.components.battery import Battery
from evpipe.components.cell import Cell
from evpipe.components.controller import Controller
from evpipe.components.inverter import Inverter
from evpipe.components.motor import Motor
from evpipe.components.transmission import Transmission
from evpipe.components.vehicle import Vehicle

#: config section -> parameter class, in kernel order.
COMPONENTS = {
    "vehicle": Vehicle,
    "cell": Cell,
    "battery": Battery,
    "inverter": Inverter,
    "motor": Motor,
    "transmission": Transmission,
    "controller": Controller,
}

__all__ = [
    "COMPONENTS", "ConfigError", "build_component", "Battery", "Cell", "Controller", "Inverter",
    "Motor", "Transmission", "Vehicle",
]
