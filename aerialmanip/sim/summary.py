"""The numbers a run is judged by (``summary.json``), computed from a :class:`SimResult`."""

from __future__ import annotations

import numpy as np

from .. import frames
from .result import SimResult


def summarize(result: SimResult) -> dict:
    """Errors, observer accuracy, actuator use and speed of a run.

    Position errors are ``p_WB - p_ref_W``; "controlled axes" are those the
    scenario's controller regulates (the thesis's: z only).  Observer errors are
    taken after the scenario's transient.  Angles in degrees where the key says so.
    """
    meta, parameters = result.meta, result.meta.get("parameters", {})
    after = result.t >= float(parameters.get("transient", 0.0))
    if not np.any(after):
        after = np.ones_like(result.t, dtype=bool)
    summary = {
        "scenario": meta.get("scenario"),
        "status": meta.get("status"),
        "message": meta.get("message"),
        "duration_s": float(result.t[-1]) if len(result) else 0.0,
        "samples": len(result),
    }
    if len(result) == 0:
        return summary
    summary.update(_position_errors(result, parameters))
    summary.update(_joint_errors(result))
    summary.update(_attitude(result, after))
    summary.update(_observer_errors(result, after))
    summary.update(_actuators(result))
    if "contact_force_W" in result.channels:
        summary.update(_world(result, after))
    summary.update(_speed(meta, summary["duration_s"]))
    return summary


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else 0.0


def _position_errors(result: SimResult, parameters: dict) -> dict:
    error = result.q[:, :3] - result.p_ref_W
    norm = np.linalg.norm(error, axis=1)
    controller = parameters.get("controller", "thesis")
    axes = np.array(parameters.get("position_axes", [True] * 3), dtype=bool) if controller == "thesis" else np.ones(3, bool)
    controlled = np.linalg.norm(error[:, axes], axis=1)
    return {
        "position_rmse_m": _rms(norm),
        "position_rmse_xyz_m": [_rms(error[:, i]) for i in range(3)],
        "position_max_error_m": float(np.max(norm)),
        "position_final_error_m": float(norm[-1]),
        "position_rmse_controlled_axes_m": _rms(controlled),
        "position_final_error_controlled_axes_m": float(controlled[-1]),
        "controlled_axes": "".join(name for name, on in zip("xyz", axes) if on),
    }


def _joint_errors(result: SimResult) -> dict:
    if result.q_arm_ref.shape[1] == 0:
        return {}
    error = result.q[:, 7:] - result.q_arm_ref
    return {
        "joint_rmse_deg": [float(np.degrees(_rms(error[:, j]))) for j in range(error.shape[1])],
        "joint_max_error_deg": [float(np.degrees(np.max(np.abs(error[:, j])))) for j in range(error.shape[1])],
        "joint_final_error_deg": [float(np.degrees(abs(error[-1, j]))) for j in range(error.shape[1])],
    }


def _attitude(result: SimResult, after: np.ndarray) -> dict:
    tilt = np.degrees(np.arccos(np.clip(frames.world_z_of_body_z(result.q[:, 3:7]), -1.0, 1.0)))
    w_error = np.linalg.norm(result.v[:, 3:6] - result.w_ref_B, axis=1)
    attitude = result.channels.get("attitude_error_deg")
    extra = {}
    if attitude is not None and np.all(np.isfinite(attitude)):
        extra = {"attitude_error_rmse_deg": _rms(attitude[after]), "attitude_error_max_deg": float(np.max(attitude[after]))}
    return extra | {
        "max_tilt_deg": float(np.max(tilt)),
        "angular_velocity_rmse_rad_s": _rms(w_error[after]),
        "angular_velocity_final_error_rad_s": float(w_error[-1]),
    }


def _observer_errors(result: SimResult, after: np.ndarray) -> dict:
    force_error = np.linalg.norm(result.F_hat_W - result.F_true_W, axis=1)[after]
    torque_error = np.linalg.norm(result.T_hat_B - result.T_true_B, axis=1)[after]
    return {
        "force_observer_rmse_m_s2": _rms(force_error),
        "force_observer_max_error_m_s2": float(np.max(force_error)),
        "torque_observer_rmse_rad_s2": _rms(torque_error),
        "torque_observer_max_error_rad_s2": float(np.max(torque_error)),
        "F_true_peak_m_s2": float(np.max(np.linalg.norm(result.F_true_W, axis=1))),
        "T_true_peak_rad_s2": float(np.max(np.linalg.norm(result.T_true_B, axis=1))),
    }


PLACED_WITHIN = 0.01
"""m: an object is placed once it stays this close to its ``place_at``."""


def _world(result: SimResult, after: np.ndarray) -> dict:
    """Contact and grasping (docs/world.md): the landing impact (the peak support force once the
    vehicle has been airborne), the contact force's peak, the observer's force error against
    the arm's reaction plus the contact force (the whole disturbance on the base), and each
    object's placement error and the time it was placed."""
    channels, t = result.channels, result.t
    support, landed = channels["support_force"], channels["landed"].astype(bool)
    airborne = np.flatnonzero(~landed)
    impact = float(np.max(support[airborne[0]:])) if airborne.size and landed[airborne[0]:].any() else None
    m_B = float(result.meta["robot"]["base_mass"])
    grasps = result.meta.get("world", {}).get("grasps", [])
    disturbance = result.F_true_W + channels["contact_force_W"] / m_B
    with_contact = np.linalg.norm(result.F_hat_W - disturbance, axis=1)[after]
    out = {
        "landed_final": bool(landed[-1]),
        "landing_impact_force_N": impact,
        "contact_force_peak_N": float(np.max(np.linalg.norm(channels["contact_force_W"], axis=1))),
        "force_observer_rmse_with_contact_m_s2": _rms(with_contact),
        "grasps": grasps,
        "grasps_held": sum(1 for grasp in grasps if grasp["kind"] == "grip" and grasp["object"] is not None),
    }
    world = result.meta.get("parameters", {}).get("world", {})
    free = [obj for obj in world.get("objects", []) if "mass" in obj]
    placements = {}
    for i, obj in enumerate(free):
        if "place_at" not in obj:
            continue
        distance = np.linalg.norm(channels["objects_q"][:, i, :3] - np.array(obj["place_at"]), axis=1)
        away = np.flatnonzero(distance > PLACED_WITHIN)
        placed_at = None if away.size and away[-1] == len(t) - 1 else float(t[away[-1] + 1] if away.size else t[0])
        placements[obj["name"]] = {"placement_error_m": float(distance[-1]), "placed_at_s": placed_at}
    if placements:
        out["placements"] = placements
    task = result.meta.get("parameters", {}).get("force_task")
    if task:
        out.update(_push(result, task, m_B))
    return out


def _push(result: SimResult, task: dict, m_B: float) -> dict:
    """A force task's tracking, once ramped in (start + ramp to end): the true contact force
    along the normal against the command, and the observer's estimate against the truth, N."""
    t, normal = result.t, np.array(task["normal_W"])
    window = (t >= task["start"] + task["ramp"]) & (t < task["end"])
    if not window.any():
        return {}
    true = -result.channels["contact_force_W"][window] @ normal
    estimate = -m_B * result.F_hat_W[window] @ normal
    return {"push_force_rmse_N": _rms(true - task["force"]), "push_force_estimate_rmse_N": _rms(estimate - true),
            "push_force_final_error_N": float(true[-1] - task["force"])}


def _actuators(result: SimResult) -> dict:
    """Peaks, and the fraction of ticks saturated: counted at every control (joint-loop)
    tick by the stack when the result's meta has its counters, else sampled at log ticks."""
    rotor_peak = float(np.max(result.rotor_thrusts)) if result.rotor_thrusts.size else 0.0
    ticks = result.meta.get("ticks") or {}
    rotor_fraction, arm_fraction = float(np.mean(result.rotor_saturated)), float(np.mean(result.arm_saturated))
    if ticks.get("control_ticks"):
        rotor_fraction = ticks["rotor_saturated_ticks"] / ticks["control_ticks"]
    if ticks.get("joint_ticks"):
        arm_fraction = ticks["arm_saturated_ticks"] / ticks["joint_ticks"]
    return {
        "peak_thrust_N": float(np.max(result.thrust)),
        "peak_rotor_thrust_N": rotor_peak,
        "rotor_saturation_fraction": rotor_fraction,
        "arm_saturation_fraction": arm_fraction,
        "rotor_saturated_ticks": ticks.get("rotor_saturated_ticks"),
        "control_ticks": ticks.get("control_ticks"),
        "arm_saturated_ticks": ticks.get("arm_saturated_ticks"),
        "joint_ticks": ticks.get("joint_ticks"),
        "peak_joint_torque_N_m": [float(np.max(np.abs(result.tau_arm[:, j]))) for j in range(result.tau_arm.shape[1])],
    }


def _speed(meta: dict, simulated_s: float) -> dict:
    """Wall time, physics steps per second and the real-time factor (simulated s / wall s;
    above 1 is faster than real time)."""
    wall, steps = float(meta.get("wall_time", 0.0)), int(meta.get("steps", 0))
    simulated = steps * float(meta.get("dt", 0.0)) or simulated_s
    return {
        "wall_time_s": wall,
        "steps": steps,
        "steps_per_second": steps / wall if wall > 0 else None,
        "real_time_factor": simulated / wall if wall > 0 else None,
    }
