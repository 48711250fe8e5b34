"""Every compiled kernel against the pure-Python float implementation it replaced.

The oracles (tests/oracles/*_float.py) are the laws alone, on Python floats, as written
before issue 8; parameters and gains are the package's.  The package's facades run the
compiled kernels.  One table (``PAIRS``) holds each facade to its oracle: random inputs,
explicit tolerances (the kernels do the same arithmetic; only BLAS-summed products differ
in the last bits).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin
import pytest

from aerialmanip import actuation, control, observers
from aerialmanip.stack import compiled

from .oracles import actuation_float, joint_float, observers_float, se3_float, thesis_float

RTOL, ATOL = 1e-12, 1e-12
CASES = 200
ZERO3 = (0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def rng():
    return np.random.default_rng(8)


# -- each kernel (through its facade) and its oracle: one table of pairs ---------------------------
J_B = np.diag([0.028, 0.053, 0.029])


@dataclass
class Pair:
    """``build(robot) -> (ours, oracle)``, two callables of the same ``draw(rng)`` arguments
    returning the same named outputs; ``tolerance`` (rtol, atol), per output where named."""

    build: Callable
    draw: Callable
    tolerance: dict = field(default_factory=lambda: {"": (RTOL, ATOL)})
    check: Callable | None = None  # of every draw's outputs (ours): the regimes were exercised


def _force_observer(integrator):
    def build(robot):
        ours = observers.ForceObserver(2.5, observers.ForceObserverGains(K_ve=(4.0, 7.0, 10.0), K_F=(9.0, 16.0, 25.0)),
                                       integrator=integrator)
        state = [ZERO3, ZERO3, ZERO3]

        def oracle(v_W, f, R, dt):
            state[:] = observers_float.force_step(ours.m_B, ours.gains, integrator == "implicit", state, v_W.tolist(), f,
                                                  R.tolist(), dt)
            return {"v_hat_W": state[0], "F_hat_W": state[1]}
        return (lambda *args: dict(zip(("v_hat_W", "F_hat_W"), ours.update(*args)))), oracle

    def draw(rng):
        return rng.normal(size=3), 20.0 + rng.normal(), pin.exp3(rng.normal(size=3)), 10.0 ** rng.uniform(-5, -2)
    return Pair(build, draw)


def _torque_observer(integrator):
    J = J_B + 0.002 * np.ones((3, 3))

    def build(robot):
        gains = observers.TorqueObserverGains.table_4_1() if integrator == "explicit" else None
        ours = observers.TorqueObserver(J, gains, integrator=integrator)
        state = [ZERO3, ZERO3, ZERO3]

        def oracle(w_B, tau_B, dt):
            state[:] = observers_float.torque_step(J.tolist(), np.linalg.inv(J).tolist(), ours.gains, integrator == "implicit",
                                                   state, w_B.tolist(), tau_B.tolist(), dt)
            return {"w_hat_B": state[0], "T_hat_B": state[1]}
        return (lambda *args: dict(zip(("w_hat_B", "T_hat_B"), ours.update(*args)))), oracle

    def draw(rng):
        dt = 1e-5 if integrator == "explicit" else 10.0 ** rng.uniform(-5, -2)
        return rng.normal(size=3), 0.1 * rng.normal(size=3), dt
    return Pair(build, draw)


def _thrust(mode):
    def build(robot):
        ours = control.ThrustController(2.5, control.PositionGains(Kp=(50.0, 60.0, 100.0), Kv=(10.0, 12.0, 20.0)),
                                        axes="xyz", thrust_mode=mode)

        def oracle(*args):
            floats = [x.tolist() for x in args]
            return dict(zip(("f", "F_des_W"), thesis_float.thrust(ours.m_B, ours.gains, [float(a) for a in ours.axes],
                                                                  mode == "norm", *floats)))
        return (lambda *args: dict(zip(("f", "F_des_W"), ours.update(*args)))), oracle

    def draw(rng):
        return (rng.normal(size=3), rng.normal(size=3), pin.exp3(0.5 * rng.normal(size=3)), rng.normal(size=3),
                rng.normal(size=3), rng.normal(size=3), rng.normal(size=3))
    return Pair(build, draw)


def _rate(feedback):
    def build(robot):
        ours = control.AngularVelocityController(J_B, control.AngularVelocityGains(K1=(30.0, 40.0, 50.0)))

        def oracle(*args):
            floats = [None if x is None else x.tolist() for x in args]
            return {"tau_B": thesis_float.rate_torque(J_B.tolist(), ours.gains, *floats)}
        return (lambda *args: {"tau_B": ours.update(*args)}), oracle

    def draw(rng):  # distinct rate and acceleration references (and estimates): a slot read late shows
        return (*(rng.normal(size=3) for _ in range(4)), rng.normal(size=3) if feedback == "w_hat" else None)
    return Pair(build, draw)


SE3_OUTPUTS = ("R_d", "R_ref", "W_d", "dW_d", "e_R", "e_W", "w_ref_B", "F_des_W", "singular", "attitude_error_deg")


def _se3():
    def build(robot):
        ours = control.SE3Controller(2.5, J_B)

        def step(*args):
            f, M_B = ours.update(*args)
            return {"f": f, "M_B": M_B, **{name: getattr(ours, name) for name in SE3_OUTPUTS}}

        def oracle(p_WB, v_W, R, w_B, p_ref, yaw_ref, F_hat_W, T_hat_B):
            return se3_float.se3(ours.m_B, J_B.tolist(), ours.gains, p_WB.tolist(), v_W.tolist(), R.tolist(), w_B.tolist(),
                                 p_ref.tolist(), yaw_ref[:3].tolist(), F_hat_W.tolist(), T_hat_B.tolist())
        return step, oracle

    def draw(rng):
        return (rng.normal(size=3), rng.normal(size=3), pin.exp3(rng.normal(size=3)), rng.normal(size=3),
                rng.normal(size=(5, 3)), rng.normal(size=5), rng.normal(size=3), rng.normal(size=3))
    return Pair(build, draw, {"": (1e-11, 1e-11), "attitude_error_deg": (1e-11, 1e-9)})


def _joint_pd():
    pairs = {}

    def build(robot):
        ours, data = control.JointPDController(robot), robot.model.createData()
        pairs["robot"] = robot

        def oracle(q, dq, q_ref, dq_ref):
            return {"u": joint_float.joint_pd(robot.model, data, ours.Kp, ours.Kd, q, dq, q_ref, dq_ref)}
        return (lambda *args: {"u": ours.update(*args)}), oracle

    def draw(rng):
        robot = pairs["robot"]
        return (robot.random_configuration(rng), rng.normal(size=2), rng.normal(size=2),
                rng.normal(size=2) if rng.uniform() < 0.5 else None)
    return Pair(build, draw)


def _allocation(strategy):
    def build(robot):
        ours = actuation.RotorAllocator(robot.rotors, strategy=strategy)
        names = ("rotor_thrusts", "f_B", "tau_B", "saturated")
        return (lambda *args: dict(zip(names, ours.allocate(*args)))), \
            (lambda *args: dict(zip(names, actuation_float.allocate(ours, *args))))

    def draw(rng):
        return rng.uniform(5, 60), rng.normal(scale=0.3, size=3)

    def check(outputs):
        saturated = sum(out["saturated"] for out in outputs)
        assert 20 < saturated < CASES - 20, saturated  # both regimes were exercised
    return Pair(build, draw, {"": (1e-12, 1e-11)}, check)


PAIRS = {
    "force observer, implicit": _force_observer("implicit"),
    "force observer, explicit": _force_observer("explicit"),
    "torque observer, implicit": _torque_observer("implicit"),
    "torque observer, explicit": _torque_observer("explicit"),
    "thrust, norm": _thrust("norm"),
    "thrust, projection": _thrust("projection"),
    "rate, w_B fed back": _rate("w_B"),
    "rate, w_hat fed back": _rate("w_hat"),
    "se3": _se3(),
    "joint pd": _joint_pd(),
    "allocation, prioritized": _allocation("prioritized"),
    "allocation, clip": _allocation("clip"),
}


@pytest.mark.parametrize("name", PAIRS)
def test_every_kernel_equals_its_float_oracle(name, robot):
    pair = PAIRS[name]
    rng = np.random.default_rng(8)
    ours, oracle = pair.build(robot)
    seen = []
    for case in range(CASES):
        args = pair.draw(rng)
        a, b = ours(*args), oracle(*args)
        assert a.keys() == b.keys()
        for output in a:
            if isinstance(a[output], (bool, np.bool_)):
                assert a[output] == b[output], f"{name}: {output} at case {case}"
                continue
            rtol, atol = pair.tolerance.get(output, pair.tolerance[""])
            np.testing.assert_allclose(np.asarray(a[output], dtype=float), np.asarray(b[output], dtype=float),
                                       rtol=rtol, atol=atol, err_msg=f"{name}: {output} at case {case}")
        seen.append(a)
    if pair.check is not None:
        pair.check(seen)


# -- the fused tick: the float laws composed as the stack's contract says --------------------------
@pytest.mark.parametrize("axes", [(False, False, True), (True, True, True)], ids=["z", "xyz"])
def test_the_fused_thesis_tick_is_the_float_laws_composed(robot, axes):
    """The observers advance over the interval that ended with the ACHIEVED thrust along the
    body z of the attitude at the interval's START and the achieved torque; the thrust law
    (m_B: the body's own mass) and the rate law (w_ref and dw_ref from their own slots, the
    observer's w_hat fed back) then act on the new estimates; the allocation clips.  Held to
    the oracles, composed here, over random states and references with distinct rate and
    acceleration references, saturated and not."""
    from aerialmanip.stack import StackConfig, VehicleState, make_stack
    from aerialmanip.stack.contract import ReferenceSample
    from aerialmanip.stack.stacks import make_actuator

    config = StackConfig(position_axes=axes)
    stack, allocator = make_stack(config, robot), make_actuator(config, robot)
    gains, dt, n = stack.gains, 1e-3, robot.n_arm
    m_B, J = robot.base_mass, robot.base_inertia_B
    J_rows, J_inv = J.tolist(), np.linalg.inv(J).tolist()
    rng = np.random.default_rng(21)

    def state():
        q = robot.configuration(p_WB=rng.normal(scale=0.05, size=3) + (0, 0, 1.5), R_WB=pin.exp3(0.1 * rng.normal(size=3)),
                                q_arm=rng.normal(scale=0.3, size=n))
        return q, rng.normal(scale=0.05, size=robot.nv)

    q, v = state()
    R = robot.R_WB(q)
    stack.reset(0.0, VehicleState(q, v))
    force = (tuple(R @ v[:3]), ZERO3, tuple(R @ v[:3]))
    torque = (tuple(v[3:6]), ZERO3, tuple(v[3:6]))
    implicit = gains.observer_integrator == "implicit"
    applied_R, applied_f, applied_tau = R, 0.0, ZERO3
    saturated = 0
    for k in range(1, 101):
        q, v = state()
        R = robot.R_WB(q)
        p_ref = rng.normal(scale=0.05, size=(5, 3))
        p_ref[0, 2] += 1.5 + (20.0 if k % 3 == 0 else 0.0)  # every third reference far above: the rotors clip
        reference = ReferenceSample(p_W=p_ref, yaw=np.zeros(5), w_B=rng.normal(scale=0.05, size=3), dw_B=rng.normal(scale=0.2, size=3),
                                    q_arm=np.zeros(n), dq_arm=np.zeros(n), ddq_arm=np.zeros(n))
        out = stack.step(k * dt, VehicleState(q, v), reference)
        v_W = (R @ v[:3]).tolist()
        force = observers_float.force_step(m_B, gains.force_observer, implicit, force, v_W, applied_f, applied_R.tolist(), dt)
        torque = observers_float.torque_step(J_rows, J_inv, gains.torque_observer, implicit, torque, v[3:6].tolist(),
                                             applied_tau, dt)
        f, _ = thesis_float.thrust(m_B, gains.position, [float(a) for a in axes], True, q[:3].tolist(), v_W, R.tolist(),
                                   *(p_ref[i].tolist() for i in range(3)), force[1])
        tau_B = thesis_float.rate_torque(J_rows, gains.angular_velocity, v[3:6].tolist(), reference.w_B.tolist(),
                                         reference.dw_B.tolist(), torque[1], torque[0])
        rotors, f_B, tau_achieved, clipped = actuation_float.allocate(allocator, f, tau_B)
        context = f"tick {k}"
        for name, ours, oracle in (("v_hat_W", out.v_hat_W, force[0]), ("F_hat_W", out.F_hat_W, force[1]),
                                   ("w_hat_B", out.w_hat_B, torque[0]), ("T_hat_B", out.T_hat_B, torque[1]),
                                   ("rotor_thrusts", out.rotor_thrusts, rotors), ("tau[:3]", out.tau[:3], f_B),
                                   ("torque_B", out.torque_B, tau_achieved), ("thrust", out.thrust, f_B[2])):
            np.testing.assert_allclose(ours, oracle, rtol=1e-9, atol=1e-9, err_msg=f"{context}: {name}")
        assert out.rotor_saturated == clipped, context
        saturated += clipped
        applied_R, applied_f, applied_tau = R, f_B[2], tuple(tau_achieved)
    assert 20 < saturated < 80, saturated  # both regimes: achieved != requested in some ticks


# -- the kernels' own rotation maps, against Pinocchio's -------------------------------------------
def test_rotation_kernels_agree_with_pinocchio(rng):
    for _ in range(CASES):
        quat = pin.Quaternion(pin.exp3(rng.normal(size=3)))
        coeffs = np.array(quat.coeffs())
        R = np.array(compiled.rotation_of_quaternion(coeffs, 0)).reshape(3, 3)
        np.testing.assert_allclose(R, quat.toRotationMatrix(), rtol=0, atol=1e-15)
        for scale in (1.0, 1e-3, 1e-6, 1e-9):
            w = scale * rng.normal(size=3)
            np.testing.assert_allclose(np.array(compiled.exp3_rows(*w)).reshape(3, 3), pin.exp3(w), rtol=0, atol=2e-16 * 8)
        A, B = pin.exp3(rng.normal(size=3)), pin.exp3(rng.normal(size=3))
        angle = control.se3.angle_between_deg(A.ravel(), 0, tuple(B.ravel()))
        assert angle == pytest.approx(np.degrees(np.linalg.norm(pin.log3(A.T @ B))), abs=1e-9)


def test_free_flyer_integrate_kernel_agrees_with_pin_integrate(robot, rng):
    model = robot.model
    for _ in range(CASES):
        q = robot.random_configuration(rng)
        for scale in (1.0, 1e-3, 1e-6):
            dq = scale * rng.normal(size=robot.nv)
            ours = q.copy()
            compiled.integrate_free_flyer(ours, 0, dq, 0, 1.0, robot.nv)
            np.testing.assert_allclose(ours, pin.integrate(model, q, dq), rtol=0, atol=5e-15)


def test_the_batch_kernels_equal_one_vehicle_at_a_time(robot, rng):
    """Vehicles laid end to end in one vector tick exactly as each alone (what sweeps loop over),
    in any column order, with shared reference rows."""
    from aerialmanip import scenarios
    from aerialmanip.stack import VehicleState, make_stack
    from aerialmanip.stack.layout import reference_size

    config = scenarios.get("arm-sweep").stack_config()
    stacks = [make_stack(config, robot) for _ in range(3)]
    rows = rng.normal(size=(2, reference_size(robot.n_arm)))
    source = np.array([1, 0, 1])  # vehicles 0 and 2 fly the same references
    for stack in stacks:
        stack.reset(0.0, VehicleState(robot.random_configuration(rng), rng.normal(size=robot.nv)))
    stride = stacks[0].W.size
    W = np.concatenate([stack.W for stack in stacks])
    lanes = np.array([2, 0, 1])  # column j belongs to vehicle lanes[j]
    G = np.concatenate([stacks[i].gravity() for i in lanes])
    width = rows.shape[1]
    TAU = np.full(3 * robot.nv, np.nan)
    compiled.batch_tick(W, stride, lanes, rows.ravel(), source * width, 0, 1e-3, G, robot.nv, TAU)
    A = rng.normal(size=3 * robot.nv)
    Q, V = np.zeros(3 * robot.nq), np.zeros(3 * robot.nv)
    compiled.batch_euler_advance(W, stride, lanes, A, robot.nv, 1e-3, Q, V)
    for j, i in enumerate(lanes):
        stack = stacks[i]
        stack.tick(1e-3, rows[source[i]], 0)
        compiled.euler_advance(stack.W, 0, A[j * robot.nv:(j + 1) * robot.nv], 0, 1e-3)
        np.testing.assert_array_equal(TAU[j * robot.nv:(j + 1) * robot.nv], stack.tau)  # the plant's column
        np.testing.assert_array_equal(W[i * stride:(i + 1) * stride], stack.W)
        np.testing.assert_array_equal(Q[j * robot.nq:(j + 1) * robot.nq], stack.q)
        np.testing.assert_array_equal(V[j * robot.nv:(j + 1) * robot.nv], stack.v)


def test_chart_rate_is_pinocchio_jlog6_of_exp6(rng):
    """Jlog6(exp6(theta)) v, at angles where Pinocchio's closed forms are exact to rounding."""
    from aerialmanip.lie import chart_rate

    for angle in (1e-7, 1e-5, 0.05, 0.3, 0.99, 1.01, 2.0, 3.0):
        for _ in range(20):
            theta, v = rng.normal(size=6), rng.normal(size=6)
            theta[3:] *= angle / np.linalg.norm(theta[3:])
            out = np.zeros(6)
            chart_rate(theta, 0, v, 0, out, 0)
            np.testing.assert_allclose(out, pin.Jlog6(pin.exp6(theta)) @ v, rtol=0, atol=1e-12 * np.abs(v).max())


def test_chart_rate_is_the_rate_of_the_exponential_chart(rng):
    """The defining identity by central differences on SE(3) (Richardson-extrapolated, O(h^4)):
    exp6(theta + h rate) = exp6(theta) exp6(h v) to first order in h.

    At the RK4 chart's own angles (1e-4 to 1e-2 rad) Pinocchio's Jlog6(exp6(theta)) misses
    this by up to 2e-6 relative (its 1 - cos t cancels); the kernel's series do not.
    """
    from aerialmanip.lie import chart_rate

    def central(theta, rate, h):
        M_inv = pin.exp6(theta).inverse()
        forward = pin.log6(M_inv * pin.exp6(theta + h * rate)).vector
        backward = pin.log6(M_inv * pin.exp6(theta - h * rate)).vector
        return (forward - backward) / (2 * h)

    h = 1e-3
    for angle in (1e-4, 5e-4, 1e-3, 1e-2, 0.5):
        for _ in range(10):
            theta, v = rng.normal(size=6), rng.normal(size=6)
            theta[3:] *= angle / np.linalg.norm(theta[3:])
            rate = np.zeros(6)
            chart_rate(theta, 0, v, 0, rate, 0)
            derivative = (4.0 * central(theta, rate, h / 2) - central(theta, rate, h)) / 3.0
            np.testing.assert_allclose(derivative, v, rtol=0, atol=1e-8 * np.abs(v).max())  # pin: 2e-6


def test_rk4_stages_of_n_vehicles_equal_each_alone(robot, rng):
    """The batched RK4 glue, laid end to end, equals the one-vehicle integrator column by column."""
    from aerialmanip.sim.integrators import Q_STAGE, Q_START, RK4_ROWS, RungeKutta4, rk4_stage

    model, data, n, dt = robot.model, robot.model.createData(), 3, 1e-3
    qs = [robot.random_configuration(rng) for _ in range(n)]
    vs = [rng.normal(size=robot.nv) for _ in range(n)]
    taus = [rng.normal(size=robot.nv) + np.r_[0, 0, 27.0, np.zeros(robot.nv - 3)] for _ in range(n)]
    B, Q = np.zeros((RK4_ROWS, n * robot.nv)), np.zeros((2, n * robot.nq))
    B[0], Q[Q_START] = np.concatenate(vs), np.concatenate(qs)

    def accelerations(row_q, row_v):
        return np.concatenate([pin.aba(model, data, Q[row_q, j * robot.nq:(j + 1) * robot.nq],
                                       B[row_v, j * robot.nv:(j + 1) * robot.nv], taus[j]) for j in range(n)])
    rk4_stage(B, Q, accelerations(Q_START, 0), 1, n, dt)
    for stage in (2, 3, 4):
        rk4_stage(B, Q, accelerations(Q_STAGE, 4), stage, n, dt)
    for j in range(n):
        q_next, v_next, _ = RungeKutta4(model, data).step(qs[j], vs[j], taus[j], None, dt)
        np.testing.assert_array_equal(Q[Q_STAGE, j * robot.nq:(j + 1) * robot.nq], q_next)
        np.testing.assert_array_equal(B[4, j * robot.nv:(j + 1) * robot.nv], v_next)


def test_base_wrench_kernel_is_pinocchio_spatial_algebra(robot, rng):
    """I (a - a_g) + v x* I v on floats against pin.Inertia and pin.Motion, for random inertias."""
    from aerialmanip.dynamics import base_wrench_terms, inertia_params

    for _ in range(CASES):
        inertia = pin.Inertia.Random()
        q = robot.random_configuration(rng)
        v, a = rng.normal(size=6), rng.normal(size=6)
        out = np.zeros(6)
        base_wrench_terms(q, 0, v, 0, a, 0, inertia_params(inertia), 0, out, 0)
        R_WB = robot.R_WB(q)
        a_g = pin.Motion(R_WB.T @ np.array([0.0, 0.0, -9.81]), np.zeros(3))
        expected = inertia * (pin.Motion(a) - a_g) + pin.Motion(v).cross(inertia * pin.Motion(v))
        np.testing.assert_allclose(out, expected.vector, rtol=1e-12, atol=1e-12)
