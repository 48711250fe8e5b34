"""The batch engine's compiled pieces besides the stacks' own: the log and runaways.

Every kernel loops over the vehicles ``lanes`` whose workspaces lie end to end in one
vector W (vehicle i's at W[i * stride], see :mod:`aerialmanip.stack.compiled`); column j
of the plant's flat column-major arrays (Q (nq, n), V, TAU, A (nv, n)) belongs to vehicle
lanes[j].  Each reproduces, per vehicle, what :class:`~aerialmanip.sim.simulator.Simulator`
does in Python or through Pinocchio, and tests hold the batch to the Simulator.
"""

from __future__ import annotations

from ..dynamics import INERTIA_PARAMS, base_wrench_terms
from ..jit import kernel
from ..sim.run import per_unit_terms, state_measures
from ..stack import layout as L
from ..stack.compiled import workspace_offsets

@kernel
def log_sample(W, stride, lanes, ref, ref_base, ref_offset, A, TAU, inertias, masses, J_inv, payload_mass, LOG, s, t, wrench):
    """Row s of each vehicle's log, LOG[s, i, :], in the channel order of
    :func:`~aerialmanip.sim.run.log_channel_shapes`: the state at the step's start,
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
        row = LOG[s, i]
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
    (:class:`~aerialmanip.sim.run.DivergenceLimits`); returns how many are."""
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
