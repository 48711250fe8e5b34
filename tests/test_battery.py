"""The simulated battery pack (PX4 SITL's, drawn by the rotors' power) and PX4's battery
failsafe in the flight-mode machine (COM_LOW_BAT_ACT), on their own: no I/O."""

import math

import numpy as np
import pytest

from aerialmanip.live import px4
from aerialmanip.live.battery import CHARGE_CRITICAL, CHARGE_EMERGENCY, CHARGE_LOW, CHARGE_OK, RHO_AIR, Battery, RotorPower
from aerialmanip.errors import ConfigError

from .test_mavlink_px4 import LOWER, UPPER, view

HOVER = np.full(4, 2.7 * 9.81 / 4)  # N per rotor: a 2.7 kg vehicle hovering


def test_rotor_power_is_momentum_theory_over_the_efficiencies():
    rotors = RotorPower(disc_radius=0.1, figure_of_merit=0.5, motor_efficiency=0.8, avionics_w=0.0)
    ideal = 4 * 5.0 ** 1.5 / math.sqrt(2 * RHO_AIR * math.pi * 0.01)
    assert rotors.power(np.full(4, 5.0)) == pytest.approx(ideal / 0.4, rel=1e-12)
    assert rotors.power(np.array([-1.0, 0.0])) == 0.0  # no negative thrust draws power
    with pytest.raises(ConfigError, match="figure_of_merit"):
        RotorPower(figure_of_merit=1.5)


def test_the_pack_drains_by_the_current_the_voltage_follows_the_cell_model():
    params = px4.Parameters({"BAT1_CAPACITY": 100.0, "SIM_BAT_MIN_PCT": 0.0})
    battery = Battery(params)
    full = 3 * 4.05
    assert battery.voltage == pytest.approx(full) and battery.remaining == 1.0 and battery.charge_state == CHARGE_OK
    battery.update(0.0, True, HOVER)
    current = battery.current
    assert current == pytest.approx(battery.rotors.power(HOVER) / full, rel=1e-9)
    assert 10.0 < current < 60.0  # A: a multirotor of this size at hover
    currents = []
    for k in range(1, 11):
        battery.update(0.1 * k, True, HOVER)
        currents.append(battery.current)
    assert battery.consumed_mah == pytest.approx(sum(currents) * 0.1 / 3.6, rel=1e-12)  # A s -> mAh
    assert currents[-1] > currents[0]  # the same power from a lower voltage
    assert battery.remaining == pytest.approx(1.0 - battery.consumed_mah / 100.0, rel=1e-12)
    cell = 3.6 + battery.remaining * (4.05 - 3.6)
    assert battery.voltage == pytest.approx(3 * cell - battery.current * 0.005 * 3, rel=1e-9)
    assert battery.seconds_left() == pytest.approx(3.6 * battery.remaining * 100.0 / battery.current, rel=1e-9)


def test_the_pack_floors_at_sim_bat_min_pct_and_is_full_again_when_disarmed():
    params = px4.Parameters({"BAT1_CAPACITY": 10.0})  # SIM_BAT_MIN_PCT 50: PX4 SITL's default floor
    battery = Battery(params)
    for k in range(100):
        battery.update(0.1 * k, True, HOVER)
    assert battery.remaining == pytest.approx(0.5)
    battery.update(11.0, False, HOVER)
    assert battery.remaining == 1.0 and battery.consumed_mah == 0.0
    unknown = Battery(px4.Parameters({"BAT1_CAPACITY": -1.0}))  # PX4: no capacity, no drain
    for k in range(10):
        unknown.update(0.1 * k, True, HOVER)
    assert unknown.remaining == 1.0 and unknown.seconds_left() == math.inf


def fly_until_drained(action: int, until: float = 20.0):
    """A machine hovering at 1.5 m on a tiny pack (no floor) with COM_LOW_BAT_ACT ``action``; its events."""
    params = px4.Parameters({"BAT1_CAPACITY": 20.0, "SIM_BAT_MIN_PCT": 0.0, "COM_LOW_BAT_ACT": action})
    m = px4.Px4Machine(params, LOWER, UPPER, ground_z=0.2)
    states = []
    for k in range(int(until / 0.02)):
        t = 0.02 * k
        v = view(t=t)
        v.rotor_thrusts = HOVER
        m.update(t, v)
        m.take_commands()
        states.append(m.battery.charge_state)
    return m, states


@pytest.mark.parametrize("action, after_critical, after_emergency", [
    (0, None, None),              # warnings only: it keeps holding
    (2, px4.LAND, None),          # land at critical (already landing at emergency)
    (3, px4.RTL, px4.LAND),       # return at critical, land at emergency
])
def test_low_critical_emergency_act_once_each_by_com_low_bat_act(action, after_critical, after_emergency):
    m, states = fly_until_drained(action)
    assert {CHARGE_LOW, CHARGE_CRITICAL, CHARGE_EMERGENCY} <= set(states)
    battery_events = [e for e in m.events if e.reason.startswith("battery")]
    assert [e.reason.split(":")[0] for e in battery_events] == ["battery low", "battery critical", "battery emergency"]
    # each crossed at its threshold (the text carries the percentage then)
    percents = [int(e.reason.split(": ")[1].split("%")[0]) for e in battery_events]
    thresholds = [100 * m.params[name] for name in ("BAT_LOW_THR", "BAT_CRIT_THR", "BAT_EMERGEN_THR")]
    assert all(threshold - 1 <= percent <= threshold for percent, threshold in zip(percents, thresholds)), percents

    def mode_change_after(event):
        later = m.events[m.events.index(event) + 1:]
        return later[0].mode if later and not later[0].reason.startswith("battery") else None

    assert mode_change_after(battery_events[0]) is None  # low: a warning only
    assert mode_change_after(battery_events[1]) == (None if after_critical is None else px4.MODE_NAMES[after_critical])
    assert mode_change_after(battery_events[2]) == (None if after_emergency is None else px4.MODE_NAMES[after_emergency])
    assert m.mode == (after_emergency or after_critical or px4.HOLD)
