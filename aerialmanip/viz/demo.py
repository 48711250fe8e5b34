"""A kinematic demo flight with every channel of a SimResult, for previews, docs and tests.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .scene import _rotations

def demo_result(robot=None, duration: float = 3.0, dt: float = 0.01, scenario: str = "viz-demo"):
    """A kinematic demo flight (not a simulation) with every channel of a SimResult.

    The vehicle flies an arc while climbing, banks into its acceleration and turns its
    nose; the arm swings.  The true arm reaction comes from the robot's inverse
    dynamics along that motion; the "estimates" follow it through a first-order lag
    (0.12 s), as an observer would.  For previews, docs and tests of the viewer.
    """
    import pinocchio as pin

    from ..frames import GRAVITY
    from ..robot import load
    from ..sim.result import SimResult

    robot = load() if robot is None else robot
    if not (dt > 0 and duration >= 3 * dt):
        raise ConfigError(f"a demo flight needs dt > 0 and a duration of at least 3 dt, got {duration} s, dt {dt} s")
    t = np.arange(0.0, duration + 1e-9, dt)
    s = t / duration
    p_ref = np.stack([0.7 * np.sin(np.pi * s), 0.55 * (1 - np.cos(np.pi * s)), 1.2 + 0.35 * s], axis=1)
    # the flown path swings wide of the reference in the turn and settles back
    wide = 0.06 * np.sin(np.pi * s) ** 2
    p = p_ref + wide[:, None] * np.stack([np.sin(np.pi * s), -np.cos(np.pi * s), np.zeros_like(s)], axis=1)
    acc = np.gradient(np.gradient(p, dt, axis=0), dt, axis=0)
    yaw = 0.9 * np.sin(np.pi * s)
    q = np.zeros((len(t), robot.nq))
    for k in range(len(t)):
        thrust_dir = acc[k] + np.array([0.0, 0.0, GRAVITY])
        z_B = thrust_dir / np.linalg.norm(thrust_dir)
        x_c = np.array([np.cos(yaw[k]), np.sin(yaw[k]), 0.0])
        y_B = np.cross(z_B, x_c)
        y_B /= np.linalg.norm(y_B)
        R = np.column_stack([np.cross(y_B, z_B), y_B, z_B])
        q_arm = np.zeros(robot.nq - 7)
        if len(q_arm):
            lower, upper = robot.q_arm_lower, robot.q_arm_upper
            mid = np.where(np.isfinite(lower + upper), (lower + upper) / 2, 0.0)
            span = np.where(np.isfinite(upper - lower), (upper - lower) / 2, 1.0)
            phase = np.arange(len(q_arm))
            q_arm = mid + 0.55 * span * np.sin(2 * np.pi * (0.6 * t[k]) + phase) * np.minimum(1.0, 3 * s[k])
        q[k] = robot.configuration(p_WB=p[k], R_WB=R, q_arm=q_arm)
    v = np.zeros((len(t), robot.nv))
    for k in range(len(t) - 1):
        v[k] = pin.difference(robot.model, q[k], q[k + 1]) / dt
    v[-1] = v[-2]
    a = np.gradient(v, dt, axis=0)
    f_arm = np.zeros((len(t), 3))
    tau_arm_B = np.zeros((len(t), 3))
    if robot.n_arm:
        for k in range(len(t)):
            f_arm[k], tau_arm_B[k] = robot.arm_reaction(q[k], v[k], a[k])
    R_all = _rotations(q[:, 3:7])
    m_B = robot.base_mass
    J_B = robot.base_inertia_B
    F_true = np.einsum("nij,nj->ni", R_all, f_arm) / m_B
    T_true = np.linalg.solve(J_B, tau_arm_B.T).T
    F_hat, T_hat = _lag(F_true, dt, 0.12), _lag(T_true, dt, 0.12)
    n_arm = robot.n_arm
    thrust = robot.total_mass * np.linalg.norm(acc + [0.0, 0.0, GRAVITY], axis=1)
    n_rotors = max(len(robot.rotors), 1)
    channels = {
        "t": t, "q": q, "v": v,
        "p_ref_W": p_ref,
        "q_arm_ref": q[:, 7:], "w_ref_B": v[:, 3:6], "thrust": thrust,
        "torque_B": np.zeros((len(t), 3)), "tau_arm": np.zeros((len(t), n_arm)),
        "rotor_thrusts": np.repeat(thrust[:, None] / n_rotors, n_rotors, axis=1),
        "F_hat_W": F_hat, "F_true_W": F_true, "T_hat_B": T_hat, "T_true_B": T_true,
        "v_hat_W": np.einsum("nij,nj->ni", R_all, v[:, 0:3]), "w_hat_B": v[:, 3:6].copy(),
        "f_arm_B": f_arm, "tau_arm_B": tau_arm_B,
        "payload_mass": np.zeros(len(t)), "rotor_saturated": np.zeros(len(t), dtype=bool),
        "arm_saturated": np.zeros(len(t), dtype=bool),
    }
    meta = {
        "scenario": scenario,
        "robot": {"name": robot.name, "urdf": str(robot.urdf_path), "nq": robot.nq, "nv": robot.nv,
                  "arm_joints": list(robot.arm_joint_names), "base_mass": robot.base_mass},
        "dt": dt,
        "status": "completed",
        "message": "",
    }
    return SimResult(channels, meta)


def _lag(signal: np.ndarray, dt: float, tau: float) -> np.ndarray:
    out = np.zeros_like(signal)
    alpha = dt / (tau + dt)
    for k in range(1, len(signal)):
        out[k] = out[k - 1] + alpha * (signal[k] - out[k - 1])
    return out
