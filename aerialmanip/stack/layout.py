"""The packed layouts of the compiled stacks, generated from one schema each.

A compiled stack keeps all its state in one float vector ``x``, all its parameters
in one float vector ``p``, and reads one packed reference row per tick.  Kernels
address them by the offsets below (compile-time constants), never by slices: a
slice inside a numba kernel costs reference counting on every tick.

The schemas are the single statement of each layout; the offsets are derived from
them, and :func:`describe` prints them (docs/performance.md shows the result).
"""

from __future__ import annotations

import numpy as np

from ..control.se3 import SE3_OUT_SIZE, SE3_PARAM_SIZE
from ..control.thesis import RATE_PARAM_SIZE, THRUST_PARAM_SIZE
from ..observers import FORCE_PARAM_SIZE, FORCE_STATE_SIZE, TORQUE_PARAM_SIZE, TORQUE_STATE_SIZE


class Layout:
    """Named fields of given sizes, packed in order: ``offset(name)``, ``size``."""

    def __init__(self, fields):
        self.fields = tuple(fields)
        self.offsets = {}
        position = 0
        for name, size in self.fields:
            self.offsets[name] = position
            position += size
        self.size = position

    def offset(self, name: str) -> int:
        return self.offsets[name]

    def describe(self) -> str:
        return "\n".join(f"{self.offsets[name]:4d} {size:3d} {name}" for name, size in self.fields)


STATE = Layout((
    ("force_observer", FORCE_STATE_SIZE),    # v_hat_W, F_hat_W, v_prev_W
    ("torque_observer", TORQUE_STATE_SIZE),  # w_hat_B, T_hat_B, w_prev_B
    ("thrust", 1),                           # achieved thrust of the last tick, N
    ("torque_B", 3),                         # achieved rotor torque of the last tick, N m
    ("R_applied", 9),                        # attitude with which it was applied (row-major)
    ("last_t", 1),                           # time of the last tick, s
    ("w_ref_B", 3),                          # angular-velocity reference tracked, rad/s
    ("attitude_error_deg", 1),
    ("rotor_saturated", 1),                  # 1.0 / 0.0 at the last tick
    ("arm_saturated", 1),
    ("R_ref", 9),                            # thesis: the start turned by w_ref (row-major)
    ("se3", SE3_OUT_SIZE),                   # the SE(3) law's diagnostics block
    ("control_ticks", 1),                    # counters since reset
    ("rotor_saturated_ticks", 1),
    ("arm_saturated_ticks", 1),
    ("joint_ticks", 1),                      # joint-loop ticks (control ticks included)
))
S_FORCE = STATE.offset("force_observer")
S_TORQUE_OBS = STATE.offset("torque_observer")
S_THRUST = STATE.offset("thrust")
S_TORQUE = STATE.offset("torque_B")
S_R_APPLIED = STATE.offset("R_applied")
S_LAST_T = STATE.offset("last_t")
S_W_REF = STATE.offset("w_ref_B")
S_ATT_ERR = STATE.offset("attitude_error_deg")
S_ROTOR_SAT = STATE.offset("rotor_saturated")
S_ARM_SAT = STATE.offset("arm_saturated")
S_R_REF = STATE.offset("R_ref")
S_SE3 = STATE.offset("se3")
S_TICKS = STATE.offset("control_ticks")
S_ROTOR_SAT_TICKS = STATE.offset("rotor_saturated_ticks")
S_ARM_SAT_TICKS = STATE.offset("arm_saturated_ticks")
S_JOINT_TICKS = STATE.offset("joint_ticks")

PARAMS = Layout((
    ("control_dt", 1),        # s
    ("controller", 1),        # CONTROLLER_CODES
    ("compensation", 1),      # COMPENSATION_CODES
    ("n_arm", 1),
    ("n_rotors", 1),          # 0: ideal actuator (the wrench as requested)
    ("arm_limited", 1),       # 1.0: clip joint torques at the effort limits
    ("force_observer", FORCE_PARAM_SIZE),
    ("torque_observer", TORQUE_PARAM_SIZE),
    ("thrust", THRUST_PARAM_SIZE),
    ("rate", RATE_PARAM_SIZE),
    ("se3", SE3_PARAM_SIZE),
))
"""Fixed part of the parameters; then, sized by the robot: joint gains (2 n_arm),
effort limits (n_arm), the rotor allocation block (actuation.allocation_param_size)."""
P_CONTROL_DT = PARAMS.offset("control_dt")
P_CONTROLLER = PARAMS.offset("controller")
P_COMPENSATION = PARAMS.offset("compensation")
P_N_ARM = PARAMS.offset("n_arm")
P_N_ROTORS = PARAMS.offset("n_rotors")
P_ARM_LIMITED = PARAMS.offset("arm_limited")
P_FORCE = PARAMS.offset("force_observer")
P_TORQUE_OBS = PARAMS.offset("torque_observer")
P_THRUST = PARAMS.offset("thrust")
P_RATE = PARAMS.offset("rate")
P_SE3 = PARAMS.offset("se3")
P_SIZED = PARAMS.size
"""Where the robot-sized parameters start, after the fixed ones: joint gains Kp (n),
Kd (n), effort limits (n), then the allocation block."""

P0 = STATE.size
"""Where the parameters start in a stack's workspace vector (after the state)."""

CONTROLLER_CODES = {"thesis": 0.0, "se3": 1.0}
COMPENSATION_CODES = {"observer": 0.0, "none": 1.0, "model": 2.0}

# The packed reference row: p_W (5 x 3, row by row), yaw (5), w_B (3), dw_B (3), then
# q_arm, dq_arm, ddq_arm (n_arm each).
R_P = 0
R_YAW = 15
R_W = 20
R_DW = 23
R_ARM = 26


def reference_size(n_arm: int) -> int:
    """Length of a packed reference row for n_arm joints."""
    return R_ARM + 3 * n_arm


def pack_rows(rows, p_W, yaw, w_B, dw_B, arm) -> None:
    """Write references into packed rows (N, reference_size): p_W (N, 5, 3), yaw (N, 5),
    w_B and dw_B (N, 3), arm (N, 3, n_arm): q_arm, dq_arm, ddq_arm."""
    count, n = len(rows), arm.shape[2]
    rows[:, R_P:R_YAW] = p_W.reshape(count, 15)
    rows[:, R_YAW:R_W] = yaw
    rows[:, R_W:R_DW] = w_B
    rows[:, R_DW:R_ARM] = dw_B
    rows[:, R_ARM:R_ARM + 3 * n] = arm.reshape(count, 3 * n)


def pack_reference(sample, row) -> None:
    """Write a :class:`~aerialmanip.stack.contract.ReferenceSample` into a packed row."""
    arm = np.stack([sample.q_arm, sample.dq_arm, sample.ddq_arm])
    pack_rows(row[None, :], np.asarray(sample.p_W)[None], np.asarray(sample.yaw)[None], np.asarray(sample.w_B)[None],
              np.asarray(sample.dw_B)[None], arm[None])


def describe() -> str:
    """The state and parameter layouts, one field a line (offset, size, name)."""
    return "state x:\n" + STATE.describe() + "\nparameters p:\n" + PARAMS.describe()
