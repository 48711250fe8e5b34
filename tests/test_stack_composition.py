"""How the compiled stack feeds its observers: with what was APPLIED, when it was applied.

The force observer advances over the interval that just ended with the thrust the
rotors ACHIEVED (after saturation) and the attitude at the interval's START (the
thrust acted along that body axis); the torque observer with the achieved torque.
Each test replays two ticks through the observers' own facades and compares: the
mutants "attitude of the wrong instant" and "requested instead of achieved" fail.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from aerialmanip import frames, observers, scenarios
from aerialmanip.stack import VehicleState, make_stack
from aerialmanip.sim.references import ScenarioReferences


def _two_ticks(robot, rng, climb: float = 0.0):
    """A stack ticked at t = 0 (attitude R1) then at t = dt (attitude R2, another velocity)."""
    scenario = scenarios.get("arm-sweep")
    config = scenario.stack_config()
    stack = make_stack(config, robot)
    references = ScenarioReferences(scenario.references, robot.n_arm)
    reference = references.sample(0.0)
    reference.p_W = reference.p_W.copy()
    reference.p_W[0, 2] += climb  # a far reference saturates the rotors
    R1, R2 = pin.exp3(0.3 * rng.normal(size=3)), pin.exp3(0.3 * rng.normal(size=3))
    q1 = robot.configuration(p_WB=[0, 0, 1.5], R_WB=R1, q_arm=[0.2, -0.1])
    q2 = robot.configuration(p_WB=[0, 0, 1.5], R_WB=R2, q_arm=[0.2, -0.1])
    v1, v2 = rng.normal(scale=0.3, size=robot.nv), rng.normal(scale=0.3, size=robot.nv)
    stack.reset(0.0, VehicleState(q1, v1))
    first = stack.step(0.0, VehicleState(q1, v1), reference).copy()
    force = observers.ForceObserver.for_robot(robot, stack.gains.force_observer)
    torque = observers.TorqueObserver.for_robot(robot, stack.gains.torque_observer)
    force.reset(v_hat_W=first.v_hat_W, F_hat_W=first.F_hat_W, v_W=first.v_hat_W)
    torque.reset(w_hat_B=first.w_hat_B, T_hat_B=first.T_hat_B, w_B=first.w_hat_B)
    second = stack.step(config.control_dt, VehicleState(q2, v2), reference)
    return first, second, force, torque, (R1, R2, v2), config.control_dt


def test_the_force_observer_sees_the_attitude_at_the_start_of_the_interval(robot, rng):
    first, second, force, _, (R1, R2, v2), dt = _two_ticks(robot, rng)
    v_W = R2 @ v2[:3]
    _, F_start = force.update(v_W, first.thrust, R1, dt)
    np.testing.assert_allclose(second.F_hat_W, F_start, rtol=1e-12, atol=1e-12)
    force.reset(v_hat_W=first.v_hat_W, F_hat_W=first.F_hat_W)
    _, F_end = force.update(v_W, first.thrust, R2, dt)
    assert np.linalg.norm(F_end - F_start) > 1e-6  # far beyond the 1e-12 above: the test tells the instants apart


def test_the_observers_are_fed_the_achieved_not_the_requested_wrench(robot, rng):
    first, second, force, torque, (R1, R2, v2), dt = _two_ticks(robot, rng, climb=50.0)
    assert first.rotor_saturated  # the request was clipped: achieved != requested
    limits = np.array([rotor.max_thrust for rotor in robot.rotors])
    assert np.all(first.rotor_thrusts <= limits + 1e-12) and first.thrust < 4 * limits[0] + 1e-9
    _, F_hat = force.update(R2 @ v2[:3], first.thrust, R1, dt)
    np.testing.assert_allclose(second.F_hat_W, F_hat, rtol=1e-12, atol=1e-12)
    _, T_hat = torque.update(v2[3:6], first.torque_B, dt)
    np.testing.assert_allclose(second.T_hat_B, T_hat, rtol=1e-12, atol=1e-12)
    # the achieved wrench is the allocation's: rotor thrusts through the wrench matrix
    from aerialmanip.actuation import rotor_wrench_matrix

    wrench = rotor_wrench_matrix(robot.rotors) @ first.rotor_thrusts
    np.testing.assert_allclose(first.tau[:6], wrench, rtol=1e-12, atol=1e-12)
    # ... and what the observers were fed above (thrust, torque_B) is that wrench, the plant's
    assert first.thrust == pytest.approx(first.tau[2], rel=1e-12)
    np.testing.assert_allclose(first.torque_B, first.tau[3:6], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("kind", ["force", "torque"])
def test_the_explicit_observer_step_is_its_rates_times_dt(rng, kind):
    """rates() are the continuous right-hand sides: the explicit step is exactly x + dt rates."""
    dt = 1e-4
    R = pin.exp3(rng.normal(size=3))  # a tilted attitude: the thrust direction matters
    if kind == "force":
        observer = observers.ForceObserver(2.5, integrator="explicit")
        v_hat, F_hat, v = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        observer.reset(v_hat_W=v_hat, F_hat_W=F_hat, v_W=v)
        dv_hat, dF_hat = observer.rates(v, 30.0, R)
        v_next, F_next = observer.update(rng.normal(size=3), 30.0, R, dt)
        np.testing.assert_allclose(v_next, v_hat + dt * dv_hat, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(F_next, F_hat + dt * dF_hat, rtol=1e-12, atol=1e-12)
    else:
        J = R @ np.diag([0.028, 0.053, 0.029]) @ R.T  # a full inertia, not a diagonal one
        observer = observers.TorqueObserver(J, integrator="explicit")
        w_hat, T_hat, w, tau = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        observer.reset(w_hat_B=w_hat, T_hat_B=T_hat, w_B=w)
        dw_hat, dT_hat = observer.rates(w, tau)
        w_next, T_next = observer.update(rng.normal(size=3), tau, dt)
        np.testing.assert_allclose(w_next, w_hat + dt * dw_hat, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(T_next, T_hat + dt * dT_hat, rtol=1e-12, atol=1e-12)


def _at_rest(robot, reference_changes):
    """A thesis stack's first tick (dt = 0: the observers hold their zero estimates) at
    rest, level, on its position reference, with the reference's other fields changed."""
    from aerialmanip.stack import StackConfig
    from aerialmanip.stack.contract import ReferenceSample

    n = robot.n_arm
    stack = make_stack(StackConfig(), robot)
    q, v = robot.configuration(p_WB=[0.0, 0.0, 1.5]), np.zeros(robot.nv)
    p_W = np.zeros((5, 3))
    p_W[0] = (0.0, 0.0, 1.5)
    fields = dict(p_W=p_W, yaw=np.zeros(5), w_B=np.zeros(3), dw_B=np.zeros(3), q_arm=np.zeros(n), dq_arm=np.zeros(n),
                  ddq_arm=np.zeros(n))
    stack.reset(0.0, VehicleState(q, v))
    out = stack.step(0.0, VehicleState(q, v), ReferenceSample(**{**fields, **reference_changes}))
    assert not out.rotor_saturated
    return stack, out


def test_at_rest_on_its_reference_the_thrust_law_asks_the_bodys_own_weight(robot):
    """Eq 3.5's m is the body's own mass: the arm's weight is the force observer's to find
    (docs/observers.md).  The total mass would ask (m_B + m_arm) g."""
    _, out = _at_rest(robot, {})
    assert out.thrust == pytest.approx(robot.base_mass * frames.GRAVITY, rel=1e-12)
    assert abs(out.thrust - robot.total_mass * frames.GRAVITY) > 0.1  # the mutant is far off


def test_the_rate_law_reads_the_rate_and_acceleration_references_from_their_own_slots(robot):
    """At rest with zero estimates eq 3.6 is tau_B = J_B (K1 w_ref + dw_ref): distinct rate
    and acceleration references, per axis, tell every slot apart."""
    w_ref, dw_ref = np.array([0.01, -0.02, 0.03]), np.array([0.5, 0.7, -0.9])
    stack, out = _at_rest(robot, {"w_B": w_ref, "dw_B": dw_ref})
    K1 = np.array(stack.gains.angular_velocity.K1)
    np.testing.assert_allclose(out.torque_B, robot.base_inertia_B @ (K1 * w_ref + dw_ref), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(out.w_ref_B, w_ref, rtol=0, atol=0)
