"""The fused compiled step of each stack, and :class:`CompiledStack`, its ControlStack.

One kernel call runs a whole control tick: both observers (eqs 3.7-3.10), the
compensation choice, the UAV controller (thesis eqs 3.5-3.6 or SE(3)), the rotor
allocation with its limits, and the arm's joint PD (eq 3.65) with its effort
limits.  The laws are the kernels of :mod:`aerialmanip.observers`,
:mod:`aerialmanip.control` and :mod:`aerialmanip.actuation`; numba inlines them here,
so they stay in their modules (which never import each other) and still fuse.

State, parameters and references are packed (:mod:`.layout`).  Two inputs come from
Pinocchio outside the kernel, once per tick: the arm's gravity torques g(q) for the
joint PD and, for ``model`` compensation only, the oracle's true arm reaction.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .. import frames
from ..lie import exp3_rows, integrate_free_flyer, rotation_of_quaternion  # noqa: F401  (re-exported)
from ..actuation import allocate_rotors, allocation_param_size, clip_joint_torques
from ..control.joint import joint_pd_law, joint_pd_params
from ..control.se3 import angle_between_deg, se3_law, se3_params
from ..control.thesis import rate_law, rate_params, thrust_law, thrust_params
from ..errors import ConfigError
from ..jit import kernel
from ..observers import force_observer_params, force_observer_step, torque_observer_params, torque_observer_step
from ..params import state3
from . import layout as L
from .contract import ReferenceSample, StackOutput, VehicleState
from .gains import gain_set
from .stacks import make_actuator


# -- the fused tick ------------------------------------------------------------------------------
# One workspace vector W per stack: [x | p (fixed) | p (sized by the robot) | q | v | tau | rotors |
# oracle].  Few array arguments matter: numba's dispatch costs per array (docs/performance.md).
@kernel
def workspace_offsets(W, b):
    """(joint gains, effort limits, allocation, q, v, tau, rotors, oracle) offsets of the
    workspace that starts at W[b] (several vehicles' workspaces may share one vector)."""
    n = int(W[b + L.P0 + L.P_N_ARM])
    r = int(W[b + L.P0 + L.P_N_ROTORS])
    joint = b + L.P0 + L.P_SIZED
    limit = joint + 2 * n
    alloc = limit + n
    q = alloc + (2 + 13 * r if r > 0 else 0)
    v = q + 7 + n
    tau = v + 6 + n
    rotors = tau + 6 + n
    oracle = rotors + r
    return joint, limit, alloc, q, v, tau, rotors, oracle


@kernel
def arm_tick(W, b, ref, ro, g, go):
    """The arm's joint PD (eq 3.65) and effort limits, into tau[6:].  g (nv,): gravity at q."""
    n = int(W[b + L.P0 + L.P_N_ARM])
    if n == 0:
        return
    joint, limit, _, q, v, tau, _, _ = workspace_offsets(W, b)
    u = tau + 6
    # the law reads joint angles at q + 7 and rates at v + 6 of the same vector W
    W[b + L.S_JOINT_TICKS] += 1.0
    joint_pd_law(W, joint, n, g, go + 6, W, q + 7, W, v + 6, ref, ro + L.R_ARM, ro + L.R_ARM + n, W, u)
    if W[b + L.P0 + L.P_ARM_LIMITED] != 0.0:
        saturated = clip_joint_torques(W, u, W, limit, n)
        W[b + L.S_ARM_SAT] = 1.0 if saturated else 0.0
        if saturated:
            W[b + L.S_ARM_SAT_TICKS] += 1.0


@kernel
def stack_tick(W, b, ref, ro, t, g, go):
    """One control tick at time t (s) from the measured (q, v) in W: writes tau and rotors.

    ref[ro:]: the packed reference row.  g (nv,): generalized gravity at q (its arm
    part feeds the joint PD).  W's oracle slot (F_a_W, T_B) serves 'model' compensation.
    """
    P0 = b + L.P0
    _, _, alloc, q, v, tau, rotors, oracle = workspace_offsets(W, b)
    control_dt = W[P0 + L.P_CONTROL_DT]
    dt = t - W[b + L.S_LAST_T]
    if abs(dt - control_dt) < 1e-9 * control_dt:
        dt = control_dt  # k * dt differences wobble in the last bits
    W[b + L.S_LAST_T] = t
    R = rotation_of_quaternion(W, q + 3)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    v0, v1, v2, w0, w1, w2 = W[v], W[v + 1], W[v + 2], W[v + 3], W[v + 4], W[v + 5]
    vWx = r00 * v0 + r01 * v1 + r02 * v2
    vWy = r10 * v0 + r11 * v1 + r12 * v2
    vWz = r20 * v0 + r21 * v1 + r22 * v2
    # The observers advance over the interval that ended, with what was APPLIED during it:
    # the thrust of the last tick with the attitude at its start.
    a = b + L.S_R_APPLIED
    force_observer_step(W, b + L.S_FORCE, W, P0 + L.P_FORCE, vWx, vWy, vWz, W[b + L.S_THRUST], W[a + 2], W[a + 5], W[a + 8], dt)
    s = b + L.S_TORQUE
    torque_observer_step(W, b + L.S_TORQUE_OBS, W, P0 + L.P_TORQUE_OBS, w0, w1, w2, W[s], W[s + 1], W[s + 2], dt)
    compensation = W[P0 + L.P_COMPENSATION]
    if compensation == 0.0:  # observer
        f = b + L.S_FORCE + 3
        o = b + L.S_TORQUE_OBS + 3
        Fx, Fy, Fz, Tx, Ty, Tz = W[f], W[f + 1], W[f + 2], W[o], W[o + 1], W[o + 2]
    elif compensation == 2.0:  # model: the oracle
        Fx, Fy, Fz = W[oracle], W[oracle + 1], W[oracle + 2]
        Tx, Ty, Tz = W[oracle + 3], W[oracle + 4], W[oracle + 5]
    else:
        Fx = Fy = Fz = Tx = Ty = Tz = 0.0
    if W[P0 + L.P_CONTROLLER] == 0.0:  # thesis: eqs 3.5 and 3.6
        thrust, _, _, _ = thrust_law(W, P0 + L.P_THRUST, W[q], W[q + 1], W[q + 2], vWx, vWy, vWz, r02, r12, r22,
                                     ref[ro], ref[ro + 1], ref[ro + 2], ref[ro + 3], ref[ro + 4], ref[ro + 5],
                                     ref[ro + 6], ref[ro + 7], ref[ro + 8], Fx, Fy, Fz)
        h = b + L.S_TORQUE_OBS  # eq 3.6 feeds back the observer's w_hat
        w = ro + L.R_W
        d = ro + L.R_DW
        mx, my, mz = rate_law(W, P0 + L.P_RATE, w0, w1, w2, ref[w], ref[w + 1], ref[w + 2],
                              ref[d], ref[d + 1], ref[d + 2], Tx, Ty, Tz, W[h], W[h + 1], W[h + 2])
        for i in range(3):
            W[b + L.S_W_REF + i] = ref[w + i]
        turn = exp3_rows(ref[w] * control_dt, ref[w + 1] * control_dt, ref[w + 2] * control_dt)
        _turn_reference(W, b + L.S_R_REF, turn)
        W[b + L.S_ATT_ERR] = angle_between_deg(W, b + L.S_R_REF, R)
    else:  # SE(3)
        y = ro + L.R_YAW
        thrust, mx, my, mz = se3_law(W, b + L.S_SE3, W, P0 + L.P_SE3, W[q], W[q + 1], W[q + 2], vWx, vWy, vWz, R,
                                     w0, w1, w2, ref, ro + L.R_P, ref[y], ref[y + 1], ref[y + 2], Fx, Fy, Fz, Tx, Ty, Tz)
        e = b + L.S_SE3
        for i in range(3):
            W[b + L.S_W_REF + i] = W[e + 39 + i]
        sin = math.sqrt(W[e + 24] * W[e + 24] + W[e + 25] * W[e + 25] + W[e + 26] * W[e + 26])
        W[b + L.S_ATT_ERR] = math.degrees(math.atan2(sin, W[e + 42]))
    n_rotors = int(W[P0 + L.P_N_ROTORS])
    if n_rotors > 0:
        fx, fy, fz, mx, my, mz, saturated = allocate_rotors(W, alloc, n_rotors, thrust, mx, my, mz, W, rotors)
    else:  # an ideal actuator: the wrench as requested
        fx, fy, fz, saturated = 0.0, 0.0, thrust, False
    W[b + L.S_THRUST] = fz
    W[s], W[s + 1], W[s + 2] = mx, my, mz
    for i in range(9):
        W[a + i] = R[i]
    W[tau], W[tau + 1], W[tau + 2], W[tau + 3], W[tau + 4], W[tau + 5] = fx, fy, fz, mx, my, mz
    W[b + L.S_ROTOR_SAT] = 1.0 if saturated else 0.0
    W[b + L.S_TICKS] += 1.0
    if saturated:
        W[b + L.S_ROTOR_SAT_TICKS] += 1.0
    arm_tick(W, b, ref, ro, g, go)


@kernel
def _turn_reference(x, o, turn):
    """x[o:o+9] <- x[o:o+9] @ turn (row-major 3x3 products)."""
    row = [0.0, 0.0, 0.0]
    for i in range(3):
        for j in range(3):
            row[j] = x[o + 3 * i] * turn[j] + x[o + 3 * i + 1] * turn[3 + j] + x[o + 3 * i + 2] * turn[6 + j]
        for j in range(3):
            x[o + 3 * i + j] = row[j]


@kernel
def euler_advance(W, b, a, ao, dt):
    """Semi-implicit Euler on the free flyer, in place on W's (q, v): ``v += a dt``,
    ``q = q (+) v dt`` (:func:`integrate_free_flyer`)."""
    _, _, _, q, v, _, _, _ = workspace_offsets(W, b)
    nv = 6 + int(W[b + L.P0 + L.P_N_ARM])
    for i in range(nv):
        W[v + i] = W[v + i] + a[ao + i] * dt
    integrate_free_flyer(W, q, W, v, dt, nv)


# -- N vehicles: the same kernels over workspaces laid end to end (sweeps) ----------------------
# Vehicle i's workspace starts at W[i * stride]; ``lanes`` lists the vehicles to step, in the
# order of the columns of the plant's arrays (vehicle lanes[j] is column j: its gravity at
# G[j * nv]); its reference row at ref[ref_base[i] + ref_offset] (vehicles flying the same
# references share their rows).
@kernel
def batch_tick(W, stride, lanes, ref, ref_base, ref_offset, t, G, nv, TAU):
    """:func:`stack_tick` for the vehicles ``lanes`` (layout above); each new tau is copied to
    column j of the flat column-major TAU (nv, n) too, where the plant reads it."""
    for j in range(lanes.size):
        i = lanes[j]
        stack_tick(W, i * stride, ref, ref_base[i] + ref_offset, t, G, j * nv)
        _put_tau(W, i * stride, TAU, j, nv)


@kernel
def batch_arm_tick(W, stride, lanes, ref, ref_base, ref_offset, G, nv, TAU):
    """:func:`arm_tick` for the vehicles ``lanes`` (layout and TAU of :func:`batch_tick`)."""
    for j in range(lanes.size):
        i = lanes[j]
        arm_tick(W, i * stride, ref, ref_base[i] + ref_offset, G, j * nv)
        _put_tau(W, i * stride, TAU, j, nv)


@kernel
def batch_euler_advance(W, stride, lanes, A, nv, dt, Q, V):
    """:func:`euler_advance` for the vehicles ``lanes`` (column j's acceleration at A[j * nv]);
    the new (q, v) are copied to columns j of the flat column-major Q (nq, n) and V (nv, n)
    too, where the next step's plant reads them."""
    for j in range(lanes.size):
        euler_advance(W, lanes[j] * stride, A, j * nv, dt)
        _copy_state(W, lanes[j] * stride, j, Q, V, True)


@kernel
def _put_tau(W, b, TAU, j, nv):
    """Column j of the flat column-major TAU (nv, n) <- the tau of the workspace at W[b]."""
    _, _, _, _, _, tau, _, _ = workspace_offsets(W, b)
    for k in range(nv):
        TAU[j * nv + k] = W[tau + k]


@kernel
def batch_gather(W, stride, lanes, Q, V, TAU):
    """Columns j of the plant's flat column-major arrays Q (nq, n), V and TAU (nv, n) <- the
    (q, v, tau) of vehicle lanes[j]'s workspace."""
    nv = V.size // max(lanes.size, 1)
    for j in range(lanes.size):
        _copy_state(W, lanes[j] * stride, j, Q, V, True)
        _put_tau(W, lanes[j] * stride, TAU, j, nv)


@kernel
def batch_scatter(W, stride, lanes, Q, V):
    """The (q, v) of vehicle lanes[j]'s workspace <- columns j of Q (nq, n) and V (nv, n)."""
    for j in range(lanes.size):
        _copy_state(W, lanes[j] * stride, j, Q, V, False)


@kernel
def _copy_state(W, b, j, Q, V, to_columns):
    """Between the (q, v) of the workspace at W[b] and columns j of Q, V: into the columns
    (``to_columns``) or back into the workspace."""
    _, _, _, q, v, _, _, _ = workspace_offsets(W, b)
    nv = 6 + int(W[b + L.P0 + L.P_N_ARM])
    nq = nv + 1
    for k in range(nq):
        if to_columns:
            Q[j * nq + k] = W[q + k]
        else:
            W[q + k] = Q[j * nq + k]
    for k in range(nv):
        if to_columns:
            V[j * nv + k] = W[v + k]
        else:
            W[v + k] = V[j * nv + k]


# -- the stack object --------------------------------------------------------------------------
class CompiledStack:
    """A :class:`~aerialmanip.stack.contract.ControlStack` whose tick is one compiled call.

    config : :class:`~aerialmanip.stack.stacks.StackConfig`; robot : the loaded robot;
    oracle : ``oracle(q, v) -> (F_a_W, T_B)`` for 'model' compensation.

    Everything the kernels read or write lives in one workspace vector ``W``; ``q``,
    ``v``, ``tau`` and ``rotors`` are views into it (the measured state the next tick
    reads, the generalized force the plant receives, the rotor thrusts).
    """

    def __init__(self, config, robot, oracle=None):
        if config.compensation == "model" and oracle is None:
            raise ConfigError("compensation 'model' needs the simulator's oracle of the true arm reaction")
        if robot.n_arm and robot.nq - 7 != robot.n_arm:
            raise ConfigError(f"robot '{robot.name}' has arm joints with nq != nv: only revolute/prismatic joints are supported")
        self.config, self.robot, self.oracle = config, robot, oracle
        self.gains = gain_set(config.gains, robot)
        self.n_arm, self.nv = robot.n_arm, robot.nv
        actuator = make_actuator(config, robot)
        self.n_rotors = actuator.n
        self.W = self._workspace(config, robot, actuator)
        self._bind_views()
        self.reference_row = np.zeros(L.reference_size(robot.n_arm))
        self._model_compensation = config.compensation == "model"
        self._gravity_data = robot.model.createData()
        self._no_gravity = np.zeros(robot.nv)

    def _workspace(self, config, robot, actuator) -> np.ndarray:
        gains = self.gains
        integrator = gains.observer_integrator
        fixed = np.zeros(L.PARAMS.size)
        fixed[L.P_CONTROL_DT] = config.control_dt
        fixed[L.P_CONTROLLER] = L.CONTROLLER_CODES[config.controller]
        fixed[L.P_COMPENSATION] = L.COMPENSATION_CODES[config.compensation]
        fixed[L.P_N_ARM] = robot.n_arm
        fixed[L.P_N_ROTORS] = actuator.n
        fixed[L.P_ARM_LIMITED] = 1.0 if (robot.n_arm and config.actuator_limits) else 0.0
        blocks = (
            (L.P_FORCE, force_observer_params(robot.base_mass, gains.force_observer, integrator)),
            (L.P_TORQUE_OBS, torque_observer_params(robot.base_inertia_B, gains.torque_observer, integrator)),
            (L.P_THRUST, thrust_params(robot.base_mass, gains.position, config.position_axes, "norm")),
            (L.P_RATE, rate_params(robot.base_inertia_B, gains.angular_velocity)),
            (L.P_SE3, se3_params(robot.base_mass, robot.base_inertia_B, gains.se3)),
        )
        for offset, block in blocks:
            fixed[offset:offset + block.size] = block
        arm = [np.zeros(0), np.zeros(0)]
        if robot.n_arm:
            from ..control.joint import JointPDController

            joint = JointPDController(robot, gains.joint)  # validates and expands the gains
            arm = [joint_pd_params(joint.Kp, joint.Kd), np.asarray(robot.arm_effort_limit, dtype=float)]
        allocation = actuator.params()
        assert allocation.size == (allocation_param_size(actuator.n) if actuator.n else 0)
        signals = np.zeros(robot.nq + 2 * robot.nv + actuator.n + 6)  # q, v, tau, rotors, oracle
        return np.concatenate([np.zeros(L.STATE.size), fixed, *arm, allocation, signals])

    def move_workspace(self, buffer: np.ndarray) -> None:
        """Continue in ``buffer`` (a float view of W's size, e.g. a batch engine's slice of
        many workspaces): W is copied there and q, v, tau, rotors become views of it."""
        if buffer.shape != self.W.shape:
            raise ValueError(f"a workspace of {self.W.size} floats cannot move into {buffer.shape}")
        buffer[:] = self.W
        self.W = buffer
        self._bind_views()

    def _bind_views(self) -> None:
        _, _, _, q, v, tau, rotors, oracle_at = workspace_offsets(self.W, 0)
        self.q = self.W[q:q + self.robot.nq]
        self.v = self.W[v:v + self.robot.nv]
        self.tau = self.W[tau:tau + self.robot.nv]
        self.rotors = self.W[rotors:rotors + self.n_rotors]
        self._oracle_slot = self.W[oracle_at:oracle_at + 6]

    def gains_dict(self) -> dict:
        return self.gains.to_dict()

    # -- the contract ------------------------------------------------------------------------
    def reset(self, t: float, state: VehicleState, F_hat_W=None, T_hat_B=None) -> StackOutput:
        """Start at t: velocity estimates at the measured state, disturbances as given (default 0)."""
        q, v = state.q, state.v
        R_WB = frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])
        v_W, w_B = R_WB @ v[:3], np.array(v[3:6], dtype=float)
        x = self.W
        x[:L.STATE.size] = 0.0
        f, o = L.S_FORCE, L.S_TORQUE_OBS
        x[f:f + 3], x[f + 3:f + 6], x[f + 6:f + 9] = v_W, state3("CompiledStack.reset", "F_hat_W", F_hat_W), v_W
        x[o:o + 3], x[o + 3:o + 6], x[o + 6:o + 9] = w_B, state3("CompiledStack.reset", "T_hat_B", T_hat_B), w_B
        x[L.S_LAST_T] = t
        x[L.S_R_APPLIED:L.S_R_APPLIED + 9] = R_WB.ravel()
        x[L.S_R_REF:L.S_R_REF + 9] = R_WB.ravel()
        e = L.S_SE3
        x[e:e + 9] = x[e + 9:e + 18] = np.eye(3).ravel()
        x[e + 42] = 1.0
        self.q[:], self.v[:] = q, v
        self.tau[:] = 0.0
        self.rotors[:] = 0.0
        return self.output()

    def step(self, t: float, state: VehicleState, reference: ReferenceSample) -> StackOutput:
        self.q[:], self.v[:] = state.q, state.v
        L.pack_reference(reference, self.reference_row)
        self.tick(t, self.reference_row, 0)
        return self.output()

    def step_arm(self, t: float, state: VehicleState, reference: ReferenceSample) -> StackOutput:
        self.q[:], self.v[:] = state.q, state.v
        L.pack_reference(reference, self.reference_row)
        self.tick_arm(self.reference_row, 0)
        return self.output()

    # -- what the fast loop calls, on the measured state already in self.q, self.v -------------
    def gravity(self) -> np.ndarray:
        """Generalized gravity at self.q (the joint PD's g(q)); zeros for a robot without an arm."""
        if self.n_arm:
            return pin.computeGeneralizedGravity(self.robot.model, self._gravity_data, self.q)
        return self._no_gravity

    @property
    def needs_oracle(self) -> bool:
        """True for 'model' compensation: :meth:`load_oracle` before each tick."""
        return self._model_compensation

    def load_oracle(self) -> None:
        """Put the oracle's (F_a_W, T_B) at the current state where the kernel reads it."""
        F_a_W, T_B = self.oracle(self.q, self.v)
        self._oracle_slot[:3], self._oracle_slot[3:] = F_a_W, T_B

    def tick(self, t, rows, row_offset) -> None:
        """One control tick at time t (s) with the packed reference rows[row_offset:]."""
        if self._model_compensation:
            self.load_oracle()
        stack_tick(self.W, 0, rows, row_offset, t, self.gravity(), 0)

    def tick_arm(self, rows, row_offset) -> None:
        arm_tick(self.W, 0, rows, row_offset, self.gravity(), 0)

    def output(self) -> StackOutput:
        x, n = self.W, self.n_arm
        f, o = L.S_FORCE, L.S_TORQUE_OBS
        return StackOutput(
            tau=self.tau, thrust=float(x[L.S_THRUST]), torque_B=x[L.S_TORQUE:L.S_TORQUE + 3],
            tau_arm=self.tau[6:6 + n], rotor_thrusts=self.rotors,
            F_hat_W=x[f + 3:f + 6], v_hat_W=x[f:f + 3], T_hat_B=x[o + 3:o + 6], w_hat_B=x[o:o + 3],
            w_ref_B=x[L.S_W_REF:L.S_W_REF + 3], attitude_error_deg=float(x[L.S_ATT_ERR]),
            rotor_saturated=bool(x[L.S_ROTOR_SAT]), arm_saturated=bool(x[L.S_ARM_SAT]),
            control_ticks=int(x[L.S_TICKS]), rotor_saturated_ticks=int(x[L.S_ROTOR_SAT_TICKS]),
            joint_ticks=int(x[L.S_JOINT_TICKS]), arm_saturated_ticks=int(x[L.S_ARM_SAT_TICKS]),
        )


def make_stack(config, robot, oracle=None) -> CompiledStack:
    """The control stack a :class:`~aerialmanip.stack.stacks.StackConfig` asks for: the fused
    compiled stack.  ``oracle(q, v) -> (F_a_W, T_B)`` serves 'model' compensation."""
    return CompiledStack(config, robot, oracle)
