"""The live session: hover start, one operator, failsafe, recording; and its own paced process."""

from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest

from aerialmanip.live.commands import Control, Setpoint
from aerialmanip.live.session import LiveSession, SessionCore, live_scenario
from aerialmanip.sim.result import SimResult

CHUNK = 0.004  # s


@pytest.fixture
def core(robot):
    return SessionCore(live_scenario(), robot=robot)


def run(core, duration, client=None, setpoint=None, resend=0.05):
    """Advance ``duration`` s in chunks, resending ``setpoint`` from ``client`` every ``resend`` s;
    the speeds seen and the time of the first failsafe (None: none)."""
    speeds, next_send, failsafe_at = [], core.t, None
    for _ in range(int(round(duration / CHUNK))):
        if setpoint is not None and core.t >= next_send - 1e-9:
            assert core.handle(client, setpoint) is None
            next_send += resend
        core.advance(CHUNK)
        state = core.snapshot()
        speeds.append(np.linalg.norm(state["v_W"]))
        if failsafe_at is None and state["mode"] == "failsafe":
            failsafe_at = state["t"]
    return np.array(speeds), failsafe_at


def test_hover_start_does_not_sag_and_observers_start_at_the_static_reaction(core):
    first = core.snapshot()
    assert first["p_WB"] == pytest.approx([0.0, 0.0, 1.5])
    assert first["F_hat_W"] == pytest.approx(first["F_true_W"], abs=1e-6)
    assert first["T_hat_B"] == pytest.approx(first["T_true_B"], abs=1e-6)
    assert np.linalg.norm(first["F_true_W"]) > 0.5  # the arm's weight is there to be compensated
    heights = []
    for _ in range(250):
        core.advance(CHUNK)
        heights.append(core.sim.q[2])
    assert np.max(np.abs(np.array(heights) - 1.5)) < 2e-3
    assert core.snapshot()["mode"] == "hold"


def test_velocity_command_moves_the_vehicle_then_failsafe_brakes_it(core):
    run(core, 2.0, "ws:1", Setpoint(velocity_W=(1.0, 0.0, 0.0), source="ws"))
    state = core.snapshot()
    assert state["mode"] == "flying" and state["source"] == "ws" and state["operator"] == "ws:1"
    assert state["v_W"][0] == pytest.approx(1.0, abs=0.1)
    assert state["p_WB"][0] > 1.0
    last_input = core.references.last_input_t
    speeds, failsafe_at = run(core, 2.0)
    assert core.snapshot()["mode"] == "failsafe"
    assert 0.5 < failsafe_at - last_input <= 0.5 + CHUNK + 1e-9  # seen at the end of the chunk it happened in
    assert speeds[-1] < 0.05
    assert abs(core.snapshot()["p_WB"][2] - 1.5) < 0.05


def test_one_operator_at_a_time_until_takeover_or_release(core):
    assert core.handle("a", Setpoint(velocity_W=(0.2, 0.0, 0.0))) is None
    assert "a has control" in core.handle("b", Setpoint(velocity_W=(0.0, 0.2, 0.0)))
    assert core.refused == 1
    assert core.handle("b", Control("takeover")) is None
    assert core.handle("b", Setpoint(velocity_W=(0.0, 0.2, 0.0))) is None
    assert core.operator == "b"
    core.handle("a", Control("release"))  # a is no longer the operator: nothing happens
    assert core.references.mode == "flying"
    core.handle("b", Control("release"))  # the operator left: failsafe
    assert core.operator is None and core.references.mode == "failsafe"
    assert core.handle("a", Setpoint()) is None and core.references.mode == "flying"
    assert "arm_rate has 3 entries" in core.handle("a", Setpoint(arm_rate=(1.0, 2.0, 3.0)))


def test_recording_has_the_simulate_schema_and_the_commands(core, tmp_path):
    run(core, 0.5, "ws:7", Setpoint(velocity_W=(0.3, 0.0, 0.1), arm_rate=(0.2, 0.0), source="keyboard"))
    core.handle("ws:7", Control("hold", reason="test"))
    out = core.save(tmp_path / "rec", "test over")
    result = SimResult.load(out / "result.npz")
    assert result.status.value == "completed" and "test over" in result.message
    assert result.t[-1] == pytest.approx(0.5, abs=0.02)
    assert result.q[-1, 0] > 0.01
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["samples"] == len(result)
    commands = json.loads((out / "commands.json").read_text())
    assert commands[0]["source"] == "keyboard" and commands[0]["velocity_W"] == [0.3, 0.0, 0.1]
    assert commands[-1]["kind"] == "hold" and commands[-1]["reason"] == "test"
    assert result.meta["teleop"]["commands"] == len(commands)


def test_a_recorded_session_plays_back(core, tmp_path, robot):
    from aerialmanip.viz import write_flight_html

    run(core, 0.3, "a", Setpoint(velocity_W=(0.3, 0.0, 0.0)))
    out = core.save(tmp_path / "rec")
    html = write_flight_html(SimResult.load(out / "result.npz"), robot, tmp_path / "flight.html")
    assert html.stat().st_size > 10_000


def test_paced_session_in_its_own_process_streams_state_and_saves_on_sigterm(tmp_path):
    session = LiveSession(record=tmp_path / "live", quiet=True)
    states = session.subscribe()
    session.start()
    try:
        snapshots = [states.get(timeout=10) for _ in range(30)]
        assert all(s["type"] == "state" for s in snapshots)
        periods = np.diff([s["t"] for s in snapshots])
        assert np.max(periods) <= 1 / 50 + 1e-9  # simulated time between snapshots: 50 Hz or more
        assert session.send("script:1", Setpoint(velocity_W=(0.0, 0.0, 0.5), timeout=5.0))
        start_z = snapshots[-1]["p_WB"][2]
        moved = None
        for _ in range(200):
            state = states.get(timeout=10)
            if state["p_WB"][2] > start_z + 0.05:
                moved = state
                break
        assert moved is not None and moved["mode"] == "flying" and moved["operator"] == "script:1"
        os.kill(session._process.pid, signal.SIGTERM)
        saved = session.wait(timeout=30)
    finally:
        session.kill()
    assert saved is not None and saved["reason"] == "SIGTERM"
    result = SimResult.load(tmp_path / "live" / "result.npz")
    assert result.q[-1, 2] > start_z + 0.05
    assert json.loads((tmp_path / "live" / "commands.json").read_text())[0]["client"] == "script:1"


def test_a_session_that_cannot_start_says_why_in_one_line(tmp_path):
    from aerialmanip.errors import AerialManipError

    session = LiveSession(record=tmp_path / "never", robot=str(tmp_path / "missing.urdf"), quiet=True)
    with pytest.raises(AerialManipError, match="the session could not start: .*missing.urdf") as error:
        session.start()
    assert "\n" not in str(error.value)
    assert session.stop(timeout=5) is None and not session.alive


def test_a_stop_message_ends_the_session(core):
    assert core.running
    core.handle("mavlink:1", Control("stop", reason="ground station asked"))
    assert not core.running and core.stop_requested == "ground station asked"


@pytest.mark.parametrize("mode, F_expected, T_expected", [
    ("zero", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ({"F_hat_W": (0.1, -0.2, 0.3), "T_hat_B": (0.0, 0.0, 0.05)}, (0.1, -0.2, 0.3), (0.0, 0.0, 0.05)),
])
def test_the_live_start_follows_the_scenarios_observer_initial_as_simulate_does(robot, mode, F_expected, T_expected):
    """One observer-start rule (sim/observer_start.py) for simulate and teleop: the live start
    no longer resets the stack a second time at the static reaction, overriding the scenario."""
    from aerialmanip.sim.simulator import Simulator

    scenario = live_scenario().replace(observer_initial=mode)
    core = SessionCore(scenario, robot=robot)
    output = core.sim.stack.output()
    np.testing.assert_allclose(output.F_hat_W, F_expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(output.T_hat_B, T_expected, rtol=0, atol=1e-15)
    alone = Simulator(scenario, robot=robot).stack.output()  # what simulate starts the same scenario with
    np.testing.assert_array_equal(output.F_hat_W, alone.F_hat_W)
    np.testing.assert_array_equal(output.T_hat_B, alone.T_hat_B)


def test_a_chunk_is_one_advance_to_and_flies_as_step_by_step(robot):
    """SessionCore.advance runs its chunk through Simulator.advance_to (one stepper call, not one
    per physics step), and the state it reaches is the one single steps reach, bit for bit."""
    chunked, stepped = SessionCore(live_scenario(), robot=robot), SessionCore(live_scenario(), robot=robot)
    setpoint = Setpoint(velocity_W=(0.4, 0.0, 0.2), source="script")
    for core in (chunked, stepped):
        assert core.handle("me", setpoint) is None
    calls = []
    advance = chunked.sim.stepper.advance
    chunked.sim.stepper.advance = lambda run, end: (calls.append(end), advance(run, end))
    for _ in range(25):
        chunked.advance(CHUNK)
    steps = int(round(CHUNK / stepped.sim.config.dt))
    for _ in range(25 * steps):
        stepped.sim.step()
    assert len(calls) == 25 and chunked.sim.step_index == stepped.sim.step_index == 25 * steps
    np.testing.assert_array_equal(chunked.sim.q, stepped.sim.q)
    np.testing.assert_array_equal(chunked.sim.v, stepped.sim.v)


def test_the_state_says_why_the_vehicle_holds_or_failed_safe(core):
    assert core.snapshot()["mode_reason"] == "the session starts in hold"
    run(core, 0.2, "ws:1", Setpoint(velocity_W=(0.3, 0.0, 0.0)))
    assert core.snapshot()["mode"] == "flying" and core.snapshot()["mode_reason"] == ""
    run(core, 0.7)  # no more input: stale after 0.5 s
    state = core.snapshot()
    assert state["mode"] == "failsafe" and state["mode_reason"] == "no input for 0.5 s"
    run(core, 0.1, "ws:1", Setpoint())
    core.handle("ws:1", Control("release", reason="websocket closed"))
    assert core.snapshot()["mode_reason"] == "the operator ws:1 left (websocket closed)"
    core.handle("ws:2", Control("hold"))
    assert core.snapshot()["mode"] == "hold" and core.snapshot()["mode_reason"] == "hold asked by ws:2"


def test_the_pacer_says_it_cannot_keep_up_after_a_slowdown():
    import time

    from aerialmanip.live.session import MAX_BEHIND, Pacer

    pacer = Pacer(sim_start=0.0)
    pacer.wait(0.004)
    assert pacer.stats()["keeping_up"]
    time.sleep(MAX_BEHIND + 0.05)  # the process was not run for longer than the session may fall behind
    pacer.wait(0.008)
    stats = pacer.stats()
    assert stats["slowdowns"] == 1 and stats["keeping_up"] is False


def test_the_start_reports_its_steps_then_runs_at_the_priority_it_got(tmp_path):
    from aerialmanip.live.session import START_STEPS

    steps = []
    session = LiveSession(record=tmp_path / "rec", quiet=True, realtime=True)
    states = session.subscribe()
    session.start(progress=steps.append)
    try:
        assert [event["step"] for event in steps] == list(range(len(START_STEPS)))
        assert [event["stage"] for event in steps] == list(START_STEPS)
        assert all(event["steps"] == len(START_STEPS) for event in steps)
        elapsed = [event["elapsed"] for event in steps[1:]]
        assert elapsed == sorted(elapsed) and elapsed[0] >= 0.0
        assert session.priority.startswith(("real-time priority (SCHED_FIFO", "normal priority (real-time scheduling not permitted"))
        assert states.get(timeout=30)["type"] == "state"
    finally:
        saved = session.stop()
    assert saved["priority"] == session.priority
    # at real-time priority too, the subscribers hear that the session stopped before its process exits
    kinds = []
    while not kinds or kinds[-1] != "stopped":
        kinds.append(states.get(timeout=10)["type"])
    assert kinds[-1] == "stopped"


def test_an_operator_grips_a_box_in_a_world_and_the_state_says_so(robot):
    """A live session in a world (docs/world.md): the operator's gripper_close holds the box
    under the tip; a watcher may not; the snapshot carries the held object, the objects'
    poses, the contact force and the landed state; a world-less session refuses the gripper."""
    from aerialmanip import scenarios
    from aerialmanip.scenarios.world import _over
    from aerialmanip.sim.scenario import InitialState

    base = scenarios.get("pick-and-place")
    grasp_at = _over((1.0, 0.0), 0.4 + 0.06 + 0.016)
    core = SessionCore(live_scenario(base.replace(events=(), initial=InitialState(p_WB=grasp_at))), robot=robot)
    core.advance(0.2)
    core.handle("pilot", Control("takeover"))
    assert core.handle("watcher", Control("gripper_close")) == "pilot has control; send a takeover to take it"
    assert core.handle("pilot", Control("gripper_close")) is None
    state = core.snapshot()
    assert state["held"] == "box" and state["landed"] is False
    assert [obj["name"] for obj in state["objects"]] == ["box"] and len(state["contact_force_W"]) == 3
    core.advance(0.1)
    assert core.handle("pilot", Control("gripper_open")) is None and core.snapshot()["held"] is None
    assert core.commands[-1]["kind"] == "gripper_open" and core.commands[-1]["object"] == "box"
    empty = SessionCore(live_scenario(), robot=robot)
    empty.handle("pilot", Control("takeover"))
    assert empty.handle("pilot", Control("gripper_close")).startswith("no world")
    assert empty.snapshot()["held"] is None and empty.snapshot()["objects"] is None
