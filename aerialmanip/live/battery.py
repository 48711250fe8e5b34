"""The simulated battery pack of the live vehicle, as PX4 SITL's battery simulator keeps it.

PX4 SITL (``battery_simulator``) counts the charge drawn while armed against BAT1_CAPACITY,
floors the remaining charge at SIM_BAT_MIN_PCT, fills the pack again on disarming, and
gives the voltage from a linear cell model between BAT1_V_EMPTY and BAT1_V_CHARGED times
BAT1_N_CELLS.  Here the current is not PX4 SITL's constant: it is the rotors' electric
power (ideal momentum theory over each rotor's disc, :class:`RotorPower`) over the
pack's voltage, and the voltage sags by the current through BAT1_R_INTERNAL per cell.
Pure: no I/O; times are the session's (s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

RHO_AIR = 1.225
"""kg/m^3, sea-level air."""

# MAV_BATTERY_CHARGE_STATE
CHARGE_OK, CHARGE_LOW, CHARGE_CRITICAL, CHARGE_EMERGENCY = 1, 2, 3, 4
CHARGE_NAMES = {CHARGE_OK: "ok", CHARGE_LOW: "low", CHARGE_CRITICAL: "critical", CHARGE_EMERGENCY: "emergency"}


@dataclass(frozen=True)
class RotorPower:
    """How thrust becomes electric power.  disc_radius m: each rotor's; figure_of_merit and
    motor_efficiency in (0, 1]: the rotor's and the motor + ESC's; avionics_w W: drawn besides."""

    disc_radius: float = 0.12
    figure_of_merit: float = 0.6
    motor_efficiency: float = 0.8
    avionics_w: float = 5.0

    def __post_init__(self):
        for name in ("disc_radius", "figure_of_merit", "motor_efficiency"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0) or (name != "disc_radius" and value > 1.0):
                raise ConfigError(f"RotorPower.{name} must be positive and finite (at most 1 for an efficiency), got {value!r}")
        if not (math.isfinite(self.avionics_w) and self.avionics_w >= 0.0):
            raise ConfigError(f"RotorPower.avionics_w must be >= 0 W, got {self.avionics_w!r}")

    def power(self, thrusts: np.ndarray) -> float:
        """Electric power, W, of rotors giving ``thrusts`` (n,) N: sum T^1.5 / sqrt(2 rho A) / (FM eta)."""
        T = np.clip(np.asarray(thrusts, float), 0.0, None)
        ideal = float(np.sum(T ** 1.5)) / math.sqrt(2.0 * RHO_AIR * math.pi * self.disc_radius ** 2)
        return ideal / (self.figure_of_merit * self.motor_efficiency) + self.avionics_w


class Battery:
    """The pack (module doc), read from the vehicle's parameters by name (BAT1_*, BAT_*_THR,
    SIM_BAT_MIN_PCT).  After :meth:`update`: ``voltage`` V, ``current`` A, ``consumed_mah``,
    ``remaining`` (0..1) and :attr:`charge_state` (MAV_BATTERY_CHARGE_STATE)."""

    def __init__(self, params, rotors: RotorPower = RotorPower()):
        self.params, self.rotors = params, rotors
        self.consumed_mah = 0.0
        self.remaining = 1.0
        self.current = 0.0
        self._t: float | None = None
        self.voltage = self.open_circuit_voltage()

    @property
    def cells(self) -> int:
        return int(self.params["BAT1_N_CELLS"])

    def open_circuit_voltage(self) -> float:
        """V: the linear cell model at the remaining charge, times the cells."""
        empty, full = self.params["BAT1_V_EMPTY"], self.params["BAT1_V_CHARGED"]
        return self.cells * (empty + self.remaining * (full - empty))

    def update(self, t: float, armed: bool, thrusts: np.ndarray | None) -> None:
        """At session time ``t``: draw the rotors' power (``thrusts`` (n,) N) since the last update."""
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        self.current = self.rotors.power(thrusts if thrusts is not None else np.zeros(0)) / max(self.voltage, 1e-3)
        capacity = self.params["BAT1_CAPACITY"]
        if not armed:
            self.consumed_mah, self.remaining = 0.0, 1.0  # PX4 SITL: a full pack again on the ground, disarmed
        elif capacity > 0.0:
            self.consumed_mah += self.current * dt / 3.6  # A s -> mAh
            self.remaining = max(1.0 - self.consumed_mah / capacity, self.params["SIM_BAT_MIN_PCT"] / 100.0)
        sag = self.current * max(self.params["BAT1_R_INTERNAL"], 0.0) * self.cells
        self.voltage = max(self.open_circuit_voltage() - sag, 0.0)

    @property
    def charge_state(self) -> int:
        """MAV_BATTERY_CHARGE_STATE from the remaining charge and BAT_LOW_THR / BAT_CRIT_THR / BAT_EMERGEN_THR."""
        if self.remaining < self.params["BAT_EMERGEN_THR"]:
            return CHARGE_EMERGENCY
        if self.remaining < self.params["BAT_CRIT_THR"]:
            return CHARGE_CRITICAL
        if self.remaining < self.params["BAT_LOW_THR"]:
            return CHARGE_LOW
        return CHARGE_OK

    def seconds_left(self) -> float:
        """s until empty at the present current (inf: nothing drawn or no capacity set)."""
        capacity = self.params["BAT1_CAPACITY"]
        if capacity <= 0.0 or self.current <= 0.0:
            return math.inf
        return 3.6 * self.remaining * capacity / self.current
