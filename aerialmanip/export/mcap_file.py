"""A flight as an MCAP file of ROS 2 messages, for Foxglove, PlotJuggler and ``ros2 bag``.

:func:`write_mcap` turns a :class:`~aerialmanip.sim.result.SimResult` into an MCAP file with
the ``ros2`` profile: CDR messages whose schemas are the standard ROS 2 definitions
(:mod:`.ros2`), plus two JSON channels.  No ROS installation is needed.  Writing imports
the ``mcap`` package (its records, :mod:`.container`) and only when a file is written;
``mcap-ros2-support`` decodes the file back (``pip install "aerialmanip[mcap]"`` has both).

Topics (frames: ``world`` is W, ENU; the base link, e.g. ``base_link``, is B, FLU):

====================  ==========================  ================================================
topic                 type                        content
====================  ==========================  ================================================
/robot_description    std_msgs/String             the URDF text, latched, the file's first message
/tf_static            tf2_msgs/TFMessage          every fixed joint, parent link -> child link, latched
/tf                   tf2_msgs/TFMessage          world -> base link (p_WB, quat_WB) and every moving
                                                  joint's parent -> child link (forward kinematics)
/joint_states         sensor_msgs/JointState      arm joints: q_arm (rad), dq_arm (rad/s), tau_arm (N m)
/odom                 nav_msgs/Odometry           pose in world, twist (v_B, w_B) in the base link
/reference/pose       geometry_msgs/PoseStamped   p_ref_W in world (identity orientation: no attitude
                                                  reference is logged)
/reference/           sensor_msgs/JointState      q_arm_ref (rad), positions only
  joint_states
/arm_reaction/true    geometry_msgs/WrenchStamped f_arm_B (N), tau_arm_B (N m) in the base link
/arm_reaction/        geometry_msgs/WrenchStamped the observers' estimate in newtons, base link:
  estimated                                       m_B R_WB^T F_hat_W and J_B T_hat_B
/rotors/thrust        std_msgs/Float64MultiArray  each rotor's thrust, N (dimension "rotors")
/contact/wrench       geometry_msgs/WrenchStamped with a world: the total contact wrench on the robot,
                                                  contact_force_B (N), contact_torque_B (N m) about the
                                                  base origin, base link
/world/markers        visualization_msgs/         with a world: ground, objects (free ones at their
                        MarkerArray               logged poses), contact points and forces (.markers)
/imu                  sensor_msgs/Imu             with sensors: gyro (rad/s), accelerometer (m/s^2),
                                                  base link, white-noise variances on the diagonals;
                                                  no orientation (covariance[0] = -1)
/fix                  geometry_msgs/PointStamped  with sensors: the position fix in world, stamped at
                                                  the instant it measures, logged when it arrives
/estimate/odom        nav_msgs/Odometry           with sensors: the filter's pose and twist
/aerialmanip/scenario JSON                        the scenario (``meta["parameters"]``)
/aerialmanip/summary  JSON                        the run's summary (summary.json)
====================  ==========================  ================================================

Stamps are simulation time (teleop: session time) in nanoseconds; log and publish times
equal the stamp (a fix: its arrival), and messages are written in log-time order.  The
file's metadata record ``aerialmanip`` holds the package version, scenario, robot and status.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import AerialManipError, ConfigError
from . import ros2
from .ros2 import WORLD_FRAME

_NS = 1_000_000_000

_QOS = """\
- history: 1
  depth: {depth}
  reliability: 1
  durability: {durability}
  deadline:
    sec: 0
    nsec: 0
  lifespan:
    sec: 0
    nsec: 0
  liveliness: 1
  liveliness_lease_duration:
    sec: 0
    nsec: 0
  avoid_ros_namespace_conventions: false
"""
"""offered_qos_profiles (rosbag2's YAML, rmw enums): keep last, reliable; durability 1 is
transient local (latched), 2 volatile; zero durations are the defaults."""


@dataclass
class Stream:
    """One channel's messages: payloads (N bytes objects or an (N, size) uint8 array), log times (N,) ns.
    latched: offered as transient local (a late subscriber gets it); json: a JSON channel with ``json_schema``."""

    topic: str
    schema: str
    payloads: object
    log_ns: np.ndarray
    latched: bool = False
    encoding: str = "cdr"
    json_schema: dict | None = None


def write_mcap(result, path: str | os.PathLike, robot=None, summary: dict | None = None) -> Path:
    """Write ``result`` to ``path`` (.mcap); returns the path.

    robot : the robot that flew it (default: the one ``result.meta`` names, checked against
    the result).  summary : the run's summary (default: computed from the result).  The file
    is written beside ``path`` and renamed into place, so an interrupted export leaves none.
    """
    require_mcap()
    if robot is None:
        from ..viz.scene import robot_for_result

        robot = robot_for_result(result)
    else:
        from ..viz.scene import check_result_fits

        check_result_fits(result, robot)
    path = Path(path)
    if not path.parent.is_dir():
        raise ConfigError(f"--mcap {path}: its folder {path.parent} does not exist")
    streams = flight_streams(result, robot, summary)
    partial = path.with_name(path.name + ".partial")
    try:
        from mcap.well_known import Profile

        from .container import write_container

        with open(partial, "wb") as stream:
            write_container(stream, container_channels(streams), Profile.ROS2, LIBRARY, {"aerialmanip": _file_metadata(result, robot)})
        os.replace(partial, path)
    except OSError as error:
        raise ConfigError(f"--mcap {path}: cannot write it: {error.strerror or error}") from None
    finally:
        if partial.exists():
            partial.unlink()
    return path


def export_result(result_path: str | os.PathLike, path: str | os.PathLike, robot: str | None = None) -> Path:
    """``aerialmanip export RESULT.npz --mcap OUT.mcap``: read a result (and the summary.json
    beside it, when there is one) and write it with :func:`write_mcap`.  robot : a URDF or
    robot name overriding the one the result's meta names."""
    from ..sim.result import SimResult
    from ..viz.scene import robot_for_result

    require_mcap()
    result = SimResult.load(result_path)
    return write_mcap(result, path, robot=robot_for_result(result, robot), summary=_summary_beside(Path(result_path)))


def _summary_beside(result_path: Path) -> dict | None:
    """The summary.json the run wrote beside its result (None when absent or unreadable: computed then)."""
    try:
        summary = json.loads((result_path.parent / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return summary if isinstance(summary, dict) else None


def require_mcap() -> None:
    """Check that the mcap package (and its zstandard) can be imported, or say in one line how to
    install it (checked before a long run)."""
    try:
        import mcap.writer  # noqa: F401
        import zstandard  # noqa: F401
    except ImportError:
        raise AerialManipError(
            "MCAP export needs the 'mcap' package: pip install \"aerialmanip[mcap]\" (mcap, mcap-ros2-support)"
        ) from None


def container_channels(streams: list[Stream]) -> list:
    """The streams as :class:`.container.Channel`: schema text, encodings and QoS (``offered_qos_profiles``)."""
    from mcap.well_known import MessageEncoding, SchemaEncoding

    from .container import Channel

    channels = []
    for stream in streams:
        if stream.encoding == "json":
            encodings = MessageEncoding.JSON, SchemaEncoding.JSONSchema, json.dumps(stream.json_schema).encode()
            metadata = {}
        else:
            encodings = MessageEncoding.CDR, SchemaEncoding.ROS2, ros2.complete_definition(stream.schema).encode()
            metadata = {"offered_qos_profiles": _QOS.format(depth=1 if stream.latched else 10, durability=1 if stream.latched else 2)}
        channels.append(Channel(stream.topic, encodings[0], stream.schema, encodings[1], encodings[2], metadata,
                                stream.payloads, np.asarray(stream.log_ns, dtype=np.int64)))
    return channels


LIBRARY = f"aerialmanip {__version__}"
"""The MCAP header's library field."""


def _file_metadata(result, robot) -> dict:
    meta = result.meta
    return {
        "aerialmanip_version": __version__,
        "result_version": str(meta.get("version", "")),
        "scenario": str(meta.get("scenario", "")),
        "scenario_parameters": json.dumps(_json_plain(meta.get("parameters", {}))),
        "robot": robot.name,
        "urdf": str(robot.urdf_path),
        "status": str(meta.get("status", "")),
        "message": str(meta.get("message", "")),
        "sensing": str(meta.get("sensing", "truth")),
        "time": "simulation time (teleop: session time), ns",
    }


# -- the streams -----------------------------------------------------------------------------


def flight_streams(result, robot, summary: dict | None = None) -> list[Stream]:
    """Every channel of :func:`write_mcap`, in the order they are registered."""
    t_ns = stamps_ns(result.t)
    first = t_ns[:1] if len(t_ns) else np.zeros(1, dtype=np.int64)
    from .links import LinkTree

    tree = LinkTree(robot)
    base = robot.base_link
    urdf = Path(robot.urdf_path).read_text()
    streams = [
        Stream("/robot_description", "std_msgs/msg/String", [ros2.CdrLayout().string(urdf).message()], first, latched=True),
        Stream("/tf_static", "tf2_msgs/msg/TFMessage", [_static_tf(tree)], first, latched=True),
        _json_stream("/aerialmanip/scenario", "aerialmanip.Scenario", result.meta.get("parameters", {}), first),
        _json_stream("/aerialmanip/summary", "aerialmanip.Summary", summary if summary is not None else flight_summary(result), first),
        Stream("/tf", "tf2_msgs/msg/TFMessage", _tf(tree, base, result.q, t_ns), t_ns),
        Stream("/joint_states", "sensor_msgs/msg/JointState",
               _joint_states(robot, t_ns, position=result.q[:, 7:], velocity=result.v[:, 6:], effort=result.tau_arm), t_ns),
        Stream("/odom", "nav_msgs/msg/Odometry", _odometry(base, result.q[:, :7], result.v[:, :6], t_ns), t_ns),
        Stream("/reference/pose", "geometry_msgs/msg/PoseStamped", _reference_pose(result, t_ns), t_ns),
        Stream("/reference/joint_states", "sensor_msgs/msg/JointState",
               _joint_states(robot, t_ns, position=result.q_arm_ref), t_ns),
    ]
    wrenches = body_wrenches(result, robot)
    streams += [
        Stream("/arm_reaction/true", "geometry_msgs/msg/WrenchStamped",
               _wrench(base, wrenches["force_true"], wrenches["torque_true"], t_ns), t_ns),
        Stream("/arm_reaction/estimated", "geometry_msgs/msg/WrenchStamped",
               _wrench(base, wrenches["force_estimate"], wrenches["torque_estimate"], t_ns), t_ns),
        Stream("/rotors/thrust", "std_msgs/msg/Float64MultiArray", _rotor_thrusts(result, t_ns), t_ns),
    ]
    streams += _world_streams(result, base, t_ns)
    return streams + _sensing_streams(result.channels, base, result.meta.get("parameters", {}).get("sensing") or {})


def stamps_ns(t) -> np.ndarray:
    """Times (s) as integer nanoseconds, rounded to the nearest."""
    return np.rint(np.asarray(t, dtype=float) * _NS).astype(np.int64)


def flight_summary(result) -> dict:
    """What ``summary.json`` holds for ``result``: its summary and, with sensors, the estimator's."""
    from ..sensing.report import estimator_summary
    from ..sim.summary import summarize

    summary = summarize(result)
    summary.update(estimator_summary(result.channels, float(result.meta.get("parameters", {}).get("transient", 0.0))))
    return summary


def body_wrenches(result, robot) -> dict[str, np.ndarray]:
    """The arm's reaction on the body in B, true and estimated (each (N, 3), N and N m).

    True: ``f_arm_B``, ``tau_arm_B``.  Estimated: the observers' per-unit estimates back in
    newtons (docs/observers.md): ``F_a_W = R_WB f_arm_B / m_B`` gives ``m_B R_WB^T F_hat_W``,
    and ``T_B = J_B^-1 tau_arm_B`` gives ``J_B T_hat_B``, with m_B = ``meta["robot"]["base_mass"]``
    (the robot's when absent) and J_B = ``robot.base_inertia_B``.
    """
    from ..viz.scene import _rotations

    R_WB = _rotations(np.asarray(result.q)[:, 3:7])
    m_B = float((result.meta.get("robot") or {}).get("base_mass", robot.base_mass))
    J_B = np.asarray(robot.base_inertia_B, dtype=float)
    channels = result.channels
    if "f_arm_B" in channels and "tau_arm_B" in channels:
        force_true, torque_true = np.asarray(channels["f_arm_B"], float), np.asarray(channels["tau_arm_B"], float)
    else:  # an older result: the truth as the observers' units, converted the same way
        force_true = m_B * np.einsum("nji,nj->ni", R_WB, np.asarray(result.F_true_W, float))
        torque_true = np.asarray(result.T_true_B, float) @ J_B.T
    return {
        "force_true": force_true,
        "torque_true": torque_true,
        "force_estimate": m_B * np.einsum("nji,nj->ni", R_WB, np.asarray(result.F_hat_W, float)),
        "torque_estimate": np.asarray(result.T_hat_B, float) @ J_B.T,
    }


def _static_tf(tree) -> bytes:
    """One TFMessage of every fixed joint (stamp 0: static transforms hold at all times)."""
    layout = ros2.CdrLayout().uint32(len(tree.static))
    for joint, value in zip(tree.static, tree.static_placements()):
        layout.stamp().string(joint.parent_name).string(joint.child_name).float64s(None, 7, value)
    return layout.message()


def _tf(tree, base: str, q, t_ns) -> np.ndarray:
    """TFMessages: world -> base (q's p_WB, quat_WB), then each moving joint's parent -> child link."""
    q = np.asarray(q, dtype=float)
    layout = ros2.CdrLayout().uint32(1 + len(tree.moving))
    layout.header(WORLD_FRAME).string(base).float64s("base", 7)
    for k, joint in enumerate(tree.moving):
        layout.header(joint.parent_name).string(joint.child_name).float64s(f"link{k}", 7)
    links = tree.link_transforms(q)
    return layout.fill(t_ns, base=q[:, :7], **{f"link{k}": links[:, k] for k in range(len(tree.moving))})


def _joint_states(robot, t_ns, **fields) -> np.ndarray:
    """sensor_msgs/JointState of the arm joints: each of position, velocity, effort given as (N, n), the others empty."""
    names = list(robot.arm_joint_names)
    layout = ros2.CdrLayout().header("").strings(names)
    for name in ("position", "velocity", "effort"):
        layout.float64_sequence(name, len(names) if name in fields else 0)
    return layout.fill(t_ns, **{name: values for name, values in fields.items() if names})


def _odometry(child_frame: str, pose, twist, t_ns, pose_covariance=None, twist_covariance=None) -> np.ndarray:
    """nav_msgs/Odometry: pose (N, 7) in world, twist (N, 6) [linear, angular] in ``child_frame``;
    covariances (36,) row-major, zero (unknown) by default."""
    layout = ros2.CdrLayout().header(WORLD_FRAME).string(child_frame)
    layout.float64s("pose", 7).float64s(None, 36, pose_covariance).float64s("twist", 6).float64s(None, 36, twist_covariance)
    return layout.fill(t_ns, pose=pose, twist=twist)


def _reference_pose(result, t_ns) -> np.ndarray:
    pose = np.zeros((len(t_ns), 7))
    pose[:, :3] = result.p_ref_W
    pose[:, 6] = 1.0
    return ros2.CdrLayout().header(WORLD_FRAME).float64s("pose", 7).fill(t_ns, pose=pose)


def _wrench(frame: str, force, torque, t_ns) -> np.ndarray:
    return ros2.CdrLayout().header(frame).float64s("wrench", 6).fill(t_ns, wrench=np.hstack([force, torque]))


def _rotor_thrusts(result, t_ns) -> np.ndarray:
    thrusts = np.asarray(result.rotor_thrusts, dtype=float).reshape(len(t_ns), -1)
    r = thrusts.shape[1]
    layout = ros2.CdrLayout().uint32(1).string("rotors").uint32(r).uint32(r)  # layout.dim[0]: label, size, stride
    layout.uint32(0).float64_sequence("data", r)  # data_offset, data
    return layout.fill(t_ns, data=thrusts) if r else layout.fill(t_ns)


def _world_streams(result, base: str, t_ns) -> list[Stream]:
    """With a world: the contact wrench on the robot in the base link, and the scene's markers."""
    from .markers import has_world, world_markers

    if not has_world(result):
        return []
    channels = result.channels
    return [
        Stream("/contact/wrench", "geometry_msgs/msg/WrenchStamped",
               _wrench(base, channels["contact_force_B"], channels["contact_torque_B"], t_ns), t_ns),
        Stream("/world/markers", "visualization_msgs/msg/MarkerArray", world_markers(result, t_ns), t_ns),
    ]


def imu_covariances(sensing: dict) -> tuple[np.ndarray, np.ndarray]:
    """The gyro's and accelerometer's (9,) row-major covariances of one sample: the white noise's
    variance N^2 f on the diagonal (density N, rate f, docs/sensing.md), as sensor_msgs/Imu asks
    when only the variances are known; zeros ("unknown") when the scenario does not say."""
    imu = sensing.get("imu") or {}
    out = []
    for sensor in ("gyro", "accel"):
        density, rate = (imu.get(sensor) or {}).get("noise_density"), imu.get("rate")
        known = isinstance(density, (int, float)) and isinstance(rate, (int, float))
        out.append((np.eye(3) * (density**2 * rate if known else 0.0)).reshape(9))
    return out[0], out[1]


def _sensing_streams(channels: dict, base: str, sensing: dict) -> list[Stream]:
    streams = []
    if "imu_t" in channels and len(channels["imu_t"]):
        t_ns = stamps_ns(channels["imu_t"])
        gyro_covariance, accel_covariance = imu_covariances(sensing)
        layout = ros2.CdrLayout().header(base)
        layout.float64s(None, 4, [0, 0, 0, 1]).float64s(None, 9, [-1] + [0] * 8)  # no orientation estimate
        layout.float64s("gyro", 3).float64s(None, 9, gyro_covariance).float64s("accel", 3).float64s(None, 9, accel_covariance)
        streams.append(Stream("/imu", "sensor_msgs/msg/Imu",
                              layout.fill(t_ns, gyro=channels["imu_gyro_B"], accel=channels["imu_accel_B"]), t_ns))
    if "fix_t" in channels and len(channels["fix_t"]):
        t_ns = stamps_ns(channels["fix_t"])
        arrival = stamps_ns(channels["fix_arrival_t"]) if "fix_arrival_t" in channels else t_ns
        rows = ros2.CdrLayout().header(WORLD_FRAME).float64s("point", 3).fill(t_ns, point=channels["fix_p_W"])
        streams.append(Stream("/fix", "geometry_msgs/msg/PointStamped", rows, arrival))
    if "est_t" in channels and len(channels["est_t"]):
        streams.append(_estimate_stream(channels, base))
    return streams


def _estimate_stream(channels: dict, base: str) -> Stream:
    """/estimate/odom: the filter's pose, and the twist the stack read (B): R_hat^T est_v_W and
    the bias-corrected gyro of the same IMU sample."""
    from ..viz.scene import _rotations

    t_ns = stamps_ns(channels["est_t"])
    quat = np.asarray(channels["est_quat_WB"], float)
    pose = np.hstack([channels["est_p_W"], quat])
    R_hat = _rotations(quat)
    v_B = np.einsum("nji,nj->ni", R_hat, np.asarray(channels["est_v_W"], float))
    w_B = np.asarray(channels["imu_gyro_B"], float) - np.asarray(channels["est_gyro_bias_B"], float)
    return Stream("/estimate/odom", "nav_msgs/msg/Odometry", _odometry(base, pose, np.hstack([v_B, w_B]), t_ns), t_ns)


# -- JSON channels ---------------------------------------------------------------------------


def _json_stream(topic: str, schema_name: str, value, log_ns) -> Stream:
    plain = _json_plain(value)
    schema = {"title": schema_name, **json_schema(plain)}
    return Stream(topic, schema_name, [json.dumps(plain).encode()], log_ns, latched=True, encoding="json", json_schema=schema)


def _json_plain(value):
    """``value`` as strict JSON: non-finite numbers as null, tuples as lists, numpy scalars as numbers."""
    if isinstance(value, dict):
        return {str(k): _json_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_json_plain(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def json_schema(value) -> dict:
    """A JSON Schema (draft 2020-12 keywords) that ``value`` (JSON-plain) satisfies, by its types."""
    if isinstance(value, dict):
        return {"type": "object", "properties": {k: json_schema(v) for k, v in value.items()}}
    if isinstance(value, list):
        return {"type": "array", "items": json_schema(value[0]) if value and not isinstance(value[0], (dict, list)) else {}}
    if isinstance(value, bool):
        return {"type": "boolean"}
    if isinstance(value, (int, float)):
        return {"type": ["number", "null"]}
    if isinstance(value, str):
        return {"type": "string"}
    return {}
