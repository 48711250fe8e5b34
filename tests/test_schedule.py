"""The one schedule of a run (sim/schedule.py): rates as multiples of dt, events as single-step
segments, gust windows as windy segments, and nothing between them."""

from __future__ import annotations

import math

import pytest

from aerialmanip.sim.scenario import Gust, Payload, SimConfig
from aerialmanip.sim.schedule import Schedule, event_step

CONFIG = SimConfig(dt=5e-4, control_dt=1e-3, joint_control_dt=5e-4, log_dt=1e-2)


def _segments(schedule, k, end, longest=None):
    return list(schedule.segments(k, end, longest))


def test_segments_tile_the_steps_asked_in_order():
    events = (Payload(time=0.25, mass=0.1), Payload(time=0.5, mass=0.1), Gust(start=0.1, end=0.2, force_W=(1, 0, 0)))
    schedule = Schedule(CONFIG, 2000, events)
    for k, end, longest in ((0, 2000, None), (7, 1333, 64), (500, 501, None), (499, 1001, 3)):
        segments = _segments(schedule, k, end, longest)
        assert segments[0].start == k and segments[-1].stop == end
        assert all(a.stop == b.start for a, b in zip(segments, segments[1:]))
        assert all(s.start < s.stop for s in segments)
        if longest is not None:
            assert all(s.stop - s.start <= longest for s in segments)


def test_an_event_is_a_segment_of_its_one_step_and_no_other_segment_holds_one():
    schedule = Schedule(CONFIG, 2000, (Payload(time=0.25, mass=0.1), Payload(time=0.5, mass=0.1)))
    segments = _segments(schedule, 0, 2000)
    events = [s for s in segments if s.event]
    assert [(s.start, s.stop) for s in events] == [(500, 501), (1000, 1001)]
    assert event_step(0.25, CONFIG.dt) == 500 and event_step(0.2501, CONFIG.dt) == 501
    for s in segments:
        if not s.event:
            assert not any(s.start <= e < s.stop for e in (500, 1000))


def test_gust_windows_are_windy_and_the_steps_away_from_them_are_not():
    gust = Gust(start=0.1, end=0.2, force_W=(1, 0, 0))
    schedule = Schedule(CONFIG, 2000, (gust,))
    for s in _segments(schedule, 0, 2000):
        times = [k * CONFIG.dt for k in range(s.start, s.stop)]
        if any(gust.start <= t < gust.end for t in times):
            assert s.windy, s
        if s.stop * CONFIG.dt < gust.start - 2 * CONFIG.dt or s.start * CONFIG.dt > gust.end + 2 * CONFIG.dt:
            assert not s.windy, s


def test_the_ticks_follow_the_rates():
    schedule = Schedule(SimConfig(dt=1e-4, control_dt=1e-3, joint_control_dt=5e-4, log_dt=2e-3), 10_000)
    assert [k for k in range(40) if schedule.is_control(k)] == [0, 10, 20, 30]
    assert [k for k in range(40) if schedule.is_joint(k)] == [0, 5, 10, 15, 20, 25, 30, 35]
    assert [k for k in range(70) if schedule.is_log(k)] == [0, 20, 40, 60]
    assert schedule.control_tick(19) == 1 and schedule.next_event(0) == math.inf


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_a_payload_attaches_at_its_step_in_every_stepper(robot, integrator):
    """The contract and compiled steppers both attach at the schedule's step: the logged payload
    mass changes at the first log sample at or after the payload's time, in both."""
    from aerialmanip import scenarios
    from aerialmanip.sim.simulator import Simulator
    from aerialmanip.sim.steppers import ContractStepper

    scenario = scenarios.get("thesis-4.1").replace(
        duration=0.3, events=(Payload(time=0.1234, mass=0.1),),
        sim=dict(dt=5e-4, control_dt=1e-3, log_dt=5e-4, integrator=integrator))
    compiled, contract = Simulator(scenario, robot=robot), Simulator(scenario, robot=robot)
    contract.stepper = ContractStepper()
    for sim in (compiled, contract):
        result = sim.run()
        t, mass = result.channels["t"], result.channels["payload_mass"]
        first = t[mass > 0][0]
        assert first == pytest.approx(event_step(0.1234, 5e-4) * 5e-4, abs=1e-12)
        assert mass[t < first].max() == 0.0
