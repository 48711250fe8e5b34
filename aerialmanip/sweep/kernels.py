"""The batch engine's compiled pieces besides the stacks' own: gusts, the log, runaways.

Every kernel loops over the vehicles ``lanes`` whose workspaces lie end to end in one
vector W (vehicle i's at W[i * stride], see :mod:`aerialmanip.stack.compiled`); column j
of the plant's flat column-major arrays (Q (nq, n), V, TAU, A (nv, n)) belongs to vehicle
lanes[j].  Each reproduces, per vehicle, what :class:`~aerialmanip.sim.simulator.Simulator`
does in Python or through Pinocchio, and tests hold the batch to the Simulator.
"""

from __future__ import annotations

import math

import numpy as np

from ..dynamics import INERTIA_PARAMS, base_wrench_terms
from ..jit import kernel
from ..lie import rotation_of_normalised_quaternion
from ..sim.simulator import per_unit_terms, state_measures
from ..stack import layout as L
from ..stack.compiled import workspace_offsets

GUST_FIELDS = 8
"""A gust's row in the gust table: start, end (s), force_W (3,) N, torque_B (3,) N m."""


def gust_table(gusts_per_lane) -> np.ndarray:
    """(n, k, 8) rows of each vehicle's gusts, padded with gusts that never start."""
    most = max((len(gusts) for gusts in gusts_per_lane), default=0)
    table = np.zeros((len(gusts_per_lane), max(most, 1), GUST_FIELDS))
    table[:, :, 0] = math.inf
    for i, gusts in enumerate(gusts_per_lane):
        for k, gust in enumerate(gusts):
            table[i, k] = (gust.start, gust.end, *gust.force_W, *gust.torque_B)
    return table


@kernel
def add_gusts(TAU, nv, Q, nq, lanes, gusts, t):
    """Fold the gusts active at t into the base entries of TAU's columns: the summed force
    seen in B at the column's attitude, and the summed torque (as ``gust_wrench_B``).

    A free flyer's motion subspace is the identity in B, so a body wrench added to
    tau[:6] is exactly the external force ``pin.aba`` would take.
    """
    for j in range(lanes.size):
        row = gusts[lanes[j]]
        fx = fy = fz = tx = ty = tz = 0.0
        active = False
        for k in range(row.shape[0]):
            if row[k, 0] <= t < row[k, 1]:
                active = True
                fx += row[k, 2]
                fy += row[k, 3]
                fz += row[k, 4]
                tx += row[k, 5]
                ty += row[k, 6]
                tz += row[k, 7]
        if not active:
            continue
        r = rotation_of_normalised_quaternion(Q, j * nq + 3)  # as frames.rotation_from_quat_xyzw
        o = j * nv
        TAU[o] += r[0] * fx + r[3] * fy + r[6] * fz  # R_WB^T force_W
        TAU[o + 1] += r[1] * fx + r[4] * fy + r[7] * fz
        TAU[o + 2] += r[2] * fx + r[5] * fy + r[8] * fz
        TAU[o + 3] += tx
        TAU[o + 4] += ty
        TAU[o + 5] += tz


@kernel
def log_sample(W, stride, lanes, ref, ref_base, ref_offset, A, TAU, inertias, masses, J_inv, payload_mass, LOG, s, t, wrench):
    """Row s of each vehicle's log, LOG[i, s, :], in the channel order of
    :func:`~aerialmanip.sim.simulator.log_channel_shapes`: the state at the step's start,
    the reference row, the stack's output and the truth the observers are after.

    The truth: the arm's reaction on the base is what the base body's own Newton-Euler
    terms need beyond the applied wrench, ``f_arm = I_B (a - a_g) + v x* I_B v - tau[:6]``
    (the balance tests/test_dynamics.py holds to ``pin.rnea``), with the plant's base
    inertia ``inertias[i]`` (a payload on the base changes it); then the thesis's per-unit
    F_a_W and T_B with the robot's nominal m_B = masses[i] and J_B^-1.  wrench: (6,) scratch.
    """
    for j in range(lanes.size):
        i = lanes[j]
        b = i * stride
        _, _, _, q, v, tau, rotors, _ = workspace_offsets(W, b)
        n = int(W[b + L.P0 + L.P_N_ARM])
        n_rotors = int(W[b + L.P0 + L.P_N_ROTORS])
        nv = 6 + n
        row = LOG[i, s]
        c = 0
        row[c] = t
        c += 1
        for k in range(nv + 1):
            row[c + k] = W[q + k]
        c += nv + 1
        for k in range(nv):
            row[c + k] = W[v + k]
        c += nv
        r = ref_base[i] + ref_offset
        c = _copy(ref, r + L.R_P, 3, row, c)
        c = _copy(ref, r + L.R_ARM, n, row, c)
        c = _copy(W, b + L.S_W_REF, 3, row, c)
        row[c] = W[b + L.S_THRUST]
        c += 1
        c = _copy(W, b + L.S_TORQUE, 3, row, c)
        c = _copy(W, tau + 6, n, row, c)
        c = _copy(W, rotors, n_rotors, row, c)
        # the truth, from the step's acceleration and the applied generalized force
        base_wrench_terms(W, q, W, v, A, j * nv, inertias, i * INERTIA_PARAMS, wrench, 0)
        for k in range(6):
            wrench[k] -= TAU[j * nv + k]
        F0, F1, F2, T0, T1, T2 = per_unit_terms(W, q, wrench, 0, masses[i], J_inv)
        c = _copy(W, b + L.S_FORCE + 3, 3, row, c)  # F_hat_W
        row[c], row[c + 1], row[c + 2] = F0, F1, F2
        c = _copy(W, b + L.S_TORQUE_OBS + 3, 3, row, c + 3)  # T_hat_B
        row[c], row[c + 1], row[c + 2] = T0, T1, T2
        c += 3
        c = _copy(W, b + L.S_FORCE, 3, row, c)  # v_hat_W
        c = _copy(W, b + L.S_TORQUE_OBS, 3, row, c)  # w_hat_B
        c = _copy(wrench, 0, 6, row, c)  # f_arm_B, tau_arm_B
        row[c] = payload_mass[i]
        row[c + 1] = W[b + L.S_ROTOR_SAT]
        row[c + 2] = W[b + L.S_ARM_SAT]
        row[c + 3] = W[b + L.S_ATT_ERR]


@kernel
def _copy(source, o, n, row, c):
    for k in range(n):
        row[c + k] = source[o + k]
    return c + n


@kernel
def runaways(W, stride, lanes, position, speed, angular_rate, joint_rate, flags):
    """flags[j] <- True where vehicle lanes[j]'s state is not finite or beyond a limit
    (:class:`~aerialmanip.sim.simulator.DivergenceLimits`); returns how many are."""
    count = 0
    for j in range(lanes.size):
        b = lanes[j] * stride
        _, _, _, q, v, _, _, _ = workspace_offsets(W, b)
        nv = 6 + int(W[b + L.P0 + L.P_N_ARM])
        finite, p, s, w, dq = state_measures(W[q:q + nv + 1], W[v:v + nv])
        flags[j] = not finite or p > position or s > speed or w > angular_rate or dq > joint_rate
        if flags[j]:
            count += 1
    return count
