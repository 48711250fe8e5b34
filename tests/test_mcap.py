"""MCAP export: read back with mcap's reader and mcap-ros2-support's decoder, against result.npz.

Every topic's count and schema; poses, joints, wrenches equal the result's to 1e-12 at every
sample; links by forward kinematics equal Pinocchio's; every CDR message re-encodes byte for
byte through mcap-ros2-support's encoder; the command line's export, simulate, teleop and
sweep paths; the Foxglove layout names only topics and fields the file has.
"""

from __future__ import annotations

import json
import re
from collections import defaultdict
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

# mcap and mcap-ros2-support are in the test extra: without them these tests fail, not skip.
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from aerialmanip.cli import main
from aerialmanip.export import markers, ros2, write_mcap
from aerialmanip.export.mcap_file import body_wrenches, flight_summary
from aerialmanip.runner import scenario_from_arguments
from aerialmanip.sim.result import SimResult
from aerialmanip.sim.simulator import Simulator
from aerialmanip.viz.scene import _rotations

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-12
PER_SAMPLE = {
    "/tf": "tf2_msgs/msg/TFMessage",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/odom": "nav_msgs/msg/Odometry",
    "/reference/pose": "geometry_msgs/msg/PoseStamped",
    "/reference/joint_states": "sensor_msgs/msg/JointState",
    "/arm_reaction/true": "geometry_msgs/msg/WrenchStamped",
    "/arm_reaction/estimated": "geometry_msgs/msg/WrenchStamped",
    "/rotors/thrust": "std_msgs/msg/Float64MultiArray",
}
ONCE = {
    "/robot_description": "std_msgs/msg/String",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/aerialmanip/scenario": "aerialmanip.Scenario",
    "/aerialmanip/summary": "aerialmanip.Summary",
}


class JsonDecoderFactory(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


class Flight:
    """An exported flight read back: per topic, (log_time, publish_time, decoded, raw bytes, schema, channel)."""

    def __init__(self, path: Path):
        self.path = path
        self.topics = defaultdict(list)
        self.order = []
        with open(path, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
            self.summary = reader.get_summary()
            self.metadata = {record.name: record.metadata for record in reader.iter_metadata()}
            self.header = reader.get_header()
            for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
                self.topics[channel.topic].append((message.log_time, message.publish_time, decoded, message.data, schema, channel))
                self.order.append((channel.topic, message.log_time))

    def decoded(self, topic):
        return [entry[2] for entry in self.topics[topic]]

    def schemas(self) -> dict:
        return {channel.topic: self.summary.schemas[channel.schema_id].name for channel in self.summary.channels.values()}


def _stamp(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _fly(tmp_path_factory, name, **overrides):
    scenario = scenario_from_arguments("thesis-4.1", **overrides)
    result = Simulator(scenario.replace(transient=min(scenario.transient, scenario.duration / 2))).run()
    path = tmp_path_factory.mktemp(name) / "flight.mcap"
    write_mcap(result, path)
    return result, Flight(path)


@pytest.fixture(scope="module")
def truth(tmp_path_factory):
    """1.2 s of thesis-4.1 on the truth: take-off with the arm moving."""
    return _fly(tmp_path_factory, "truth", duration=1.2)


@pytest.fixture(scope="module")
def sensed(tmp_path_factory):
    """0.4 s of thesis-4.1 on motion capture and an IMU."""
    return _fly(tmp_path_factory, "sensed", duration=0.4, sensing="mocap")


# -- the file's structure ----------------------------------------------------------------------


def test_every_topic_has_its_schema_and_count(truth):
    result, flight = truth
    assert flight.schemas() == {**ONCE, **PER_SAMPLE}
    counts = {channel.topic: flight.summary.statistics.channel_message_counts[channel_id]
              for channel_id, channel in flight.summary.channels.items()}
    assert counts == {**{topic: 1 for topic in ONCE}, **{topic: len(result) for topic in PER_SAMPLE}}
    assert {topic: len(entries) for topic, entries in flight.topics.items()} == counts
    assert flight.header.profile == "ros2"
    for channel in flight.summary.channels.values():
        schema = flight.summary.schemas[channel.schema_id]
        expected = ("json", "jsonschema") if channel.topic.startswith("/aerialmanip/") else ("cdr", "ros2msg")
        assert (channel.message_encoding, schema.encoding) == expected, channel.topic


def test_the_urdf_comes_first_latched_and_log_time_never_goes_back(truth, robot):
    result, flight = truth
    assert flight.order[0] == ("/robot_description", 0)
    assert flight.decoded("/robot_description")[0].data == Path(robot.urdf_path).read_text()
    log_times = [t for _, t in flight.order]
    assert all(a <= b for a, b in zip(log_times, log_times[1:]))
    channels = {channel.topic: channel for channel in flight.summary.channels.values()}
    for topic in ("/robot_description", "/tf_static"):
        assert "durability: 1" in channels[topic].metadata["offered_qos_profiles"]  # transient local
    for topic in PER_SAMPLE:
        assert "durability: 2" in channels[topic].metadata["offered_qos_profiles"]  # volatile


def test_stamps_are_simulation_time_and_log_time_equals_them(truth):
    result, flight = truth
    t_ns = np.rint(result.t * 1e9).astype(np.int64)
    assert np.all(np.abs(t_ns * 1e-9 - result.t) <= 0.5e-9 + 1e-15)
    for topic in PER_SAMPLE:
        entries = flight.topics[topic]
        assert [log for log, *_ in entries] == t_ns.tolist(), topic
        assert [publish for _, publish, *_ in entries] == t_ns.tolist(), topic
    for topic in ("/odom", "/reference/pose", "/joint_states", "/arm_reaction/true"):
        assert [_stamp(m.header) for m in flight.decoded(topic)] == t_ns.tolist(), topic
    for message in flight.decoded("/tf"):
        assert len({_stamp(transform.header) for transform in message.transforms}) == 1


def test_file_metadata_names_the_version_scenario_and_robot(truth, robot):
    import aerialmanip

    result, flight = truth
    meta = flight.metadata["aerialmanip"]
    assert meta["aerialmanip_version"] == aerialmanip.__version__
    assert meta["scenario"] == "thesis-4.1" and meta["robot"] == robot.name
    assert json.loads(meta["scenario_parameters"]) == json.loads(json.dumps(result.meta["parameters"]))
    assert flight.decoded("/aerialmanip/scenario")[0] == json.loads(json.dumps(result.meta["parameters"]))
    summary = flight.decoded("/aerialmanip/summary")[0]
    expected = flight_summary(result)
    assert summary["samples"] == len(result) and summary["scenario"] == "thesis-4.1"
    assert summary["position_rmse_m"] == pytest.approx(expected["position_rmse_m"], rel=1e-12)


# -- the values, against result.npz ------------------------------------------------------------


def _vector(v):
    return [v.x, v.y, v.z]


def _pose(pose):
    return [pose.position.x, pose.position.y, pose.position.z,
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]


def _transform(transform):
    return _vector(transform.translation) + [transform.rotation.x, transform.rotation.y, transform.rotation.z, transform.rotation.w]


def test_odometry_is_the_base_pose_in_world_and_twist_in_body(truth, robot):
    result, flight = truth
    odometry = flight.decoded("/odom")
    assert {(m.header.frame_id, m.child_frame_id) for m in odometry} == {("world", robot.base_link)}
    np.testing.assert_allclose([_pose(m.pose.pose) for m in odometry], result.q[:, :7], rtol=0, atol=TOL)
    np.testing.assert_allclose([_vector(m.twist.twist.linear) + _vector(m.twist.twist.angular) for m in odometry],
                               result.v[:, :6], rtol=0, atol=TOL)
    reference = flight.decoded("/reference/pose")
    np.testing.assert_allclose([_pose(m.pose)[:3] for m in reference], result.p_ref_W, rtol=0, atol=TOL)
    assert {tuple(_pose(m.pose)[3:]) for m in reference} == {(0.0, 0.0, 0.0, 1.0)}


def test_joint_states_are_the_arm_positions_velocities_efforts(truth, robot):
    result, flight = truth
    states = flight.decoded("/joint_states")
    assert {tuple(m.name) for m in states} == {tuple(robot.arm_joint_names)}
    np.testing.assert_allclose([m.position for m in states], result.q[:, 7:], rtol=0, atol=TOL)
    np.testing.assert_allclose([m.velocity for m in states], result.v[:, 6:], rtol=0, atol=TOL)
    np.testing.assert_allclose([m.effort for m in states], result.tau_arm, rtol=0, atol=TOL)
    references = flight.decoded("/reference/joint_states")
    np.testing.assert_allclose([m.position for m in references], result.q_arm_ref, rtol=0, atol=TOL)
    assert all(len(m.velocity) == 0 and len(m.effort) == 0 for m in references)
    np.testing.assert_allclose([m.data for m in flight.decoded("/rotors/thrust")], result.rotor_thrusts, rtol=0, atol=TOL)
    layout = flight.decoded("/rotors/thrust")[0].layout
    assert [(d.label, d.size, d.stride) for d in layout.dim] == [("rotors", 4, 4)] and layout.data_offset == 0


def test_wrenches_are_the_truth_and_the_observer_estimate_in_newtons(truth, robot):
    result, flight = truth
    true = flight.decoded("/arm_reaction/true")
    estimated = flight.decoded("/arm_reaction/estimated")
    assert {m.header.frame_id for m in true + estimated} == {robot.base_link}
    wrench = lambda m: _vector(m.wrench.force) + _vector(m.wrench.torque)  # noqa: E731
    np.testing.assert_allclose([wrench(m) for m in true], np.hstack([result.f_arm_B, result.tau_arm_B]), rtol=0, atol=TOL)
    # docs/observers.md: F_a_W = R_WB f_arm_B / m_B (m/s^2, world), T_B = J_B^-1 tau_arm_B (rad/s^2, body)
    R_WB = _rotations(result.q[:, 3:7])
    m_B = result.meta["robot"]["base_mass"]
    J_B = robot.base_inertia_B
    force = np.array([m_B * R.T @ F for R, F in zip(R_WB, result.F_hat_W)])
    torque = result.T_hat_B @ J_B.T
    np.testing.assert_allclose([wrench(m) for m in estimated], np.hstack([force, torque]), rtol=0, atol=TOL)
    # the same conversion takes the per-unit truth onto the newtons of the arm's reaction
    converted = body_wrenches(SimResult({**result.channels, "F_hat_W": result.F_true_W, "T_hat_B": result.T_true_B},
                                        result.meta), robot)
    np.testing.assert_allclose(converted["force_estimate"], result.f_arm_B, rtol=0, atol=1e-12)
    np.testing.assert_allclose(converted["torque_estimate"], result.tau_arm_B, rtol=0, atol=1e-12)


def test_tf_animates_every_link_by_forward_kinematics(truth, robot):
    result, flight = truth
    static = flight.decoded("/tf_static")[0].transforms
    messages = flight.decoded("/tf")
    model, data = robot.model, robot.model.createData()
    links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    parents = {}
    for transform in static:
        parents[transform.child_frame_id] = (transform.header.frame_id, pin.XYZQUATToSE3(_transform(transform.transform)))
    moving = {t.child_frame_id for t in messages[0].transforms}
    assert moving | set(parents) == set(links)  # every URDF link, once
    assert not moving & set(parents)
    for i in range(0, len(result), 7):
        tree = dict(parents)
        for transform in messages[i].transforms:
            tree[transform.child_frame_id] = (transform.header.frame_id, pin.XYZQUATToSE3(_transform(transform.transform)))
        base = messages[i].transforms[0]
        assert (base.header.frame_id, base.child_frame_id) == ("world", robot.base_link)
        np.testing.assert_allclose(_transform(base.transform), result.q[i, :7], rtol=0, atol=TOL)
        pin.framesForwardKinematics(model, data, result.q[i])
        for link in links:
            placement, frame = pin.SE3.Identity(), link
            while frame != "world":
                parent, local = tree[frame]
                placement, frame = local * placement, parent
            expected = data.oMf[model.getFrameId(link)]
            np.testing.assert_allclose(placement.homogeneous, expected.homogeneous, rtol=0, atol=TOL, err_msg=link)


JOINTS_URDF = """<robot name="joints">
  <link name="body"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="slider"><inertial><mass value="0.1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="wheel"><inertial><mass value="0.1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tilted"><inertial><mass value="0.1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="body"/><child link="slider"/>
    <origin xyz="0.1 0.2 -0.3" rpy="0.3 -0.2 0.1"/><axis xyz="0.6 0 0.8"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="spin" type="continuous"><parent link="slider"/><child link="wheel"/>
    <origin xyz="0 0.1 0" rpy="0 0 0.5"/><axis xyz="0 1 0"/></joint>
  <joint name="tilt" type="revolute"><parent link="body"/><child link="tilted"/>
    <origin xyz="0 0 -0.05" rpy="1.0 0.2 -0.4"/><axis xyz="0.48 0.6 0.64"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
</robot>"""


class _ModelOnly:
    """What LinkTree reads of a robot: its Pinocchio model, base link and neutral configuration."""

    def __init__(self, model, base_link):
        self.model, self.base_link = model, base_link

    def neutral(self):
        return pin.neutral(self.model)


def test_links_at_once_equal_pinocchio_sample_by_sample(robot, borinot, rng):
    """Revolute joints (any axis) and prismatic joints at once in numpy; a continuous joint (nq = 2) per sample."""
    from aerialmanip.export.links import LinkTree, _screw_placements

    custom = _ModelOnly(pin.buildModelFromXML(JOINTS_URDF, pin.JointModelFreeFlyer()), "body")
    for model_of, vectorised in ((robot, True), (borinot, True), (custom, False)):
        tree = LinkTree(model_of)
        assert (tree._screws is not None) == vectorised
        model = model_of.model
        qs = np.array([pin.integrate(model, pin.neutral(model), rng.normal(size=model.nv) * 2) for _ in range(40)])
        fast = tree.link_transforms(qs)
        for q, rows in zip(qs, fast):
            for joint, row in zip(tree.moving, rows):
                expected = tree.placements(q, [joint])[0]
                np.testing.assert_allclose(pin.XYZQUATToSE3(row).homogeneous, pin.XYZQUATToSE3(expected).homogeneous,
                                           rtol=0, atol=TOL, err_msg=joint.child_name)
    prismatic_and_revolute = LinkTree(_ModelOnly(custom.model, "body"))
    screws = [prismatic_and_revolute._screw(joint) for joint in prismatic_and_revolute.moving]
    assert [(s is not None and s.direction is not None, s is not None and s.axis is not None) for s in screws] == [
        (True, False), (False, False), (False, True)]  # slide at once, spin per sample, tilt at once
    for joint, screw in zip(prismatic_and_revolute.moving, screws):
        if screw is None:
            continue
        values = qs[:, screw.index]
        at_once = _screw_placements(screw, values)
        for q, row in zip(qs, at_once):
            expected = prismatic_and_revolute.placements(q, [joint])[0]
            np.testing.assert_allclose(pin.XYZQUATToSE3(row).homogeneous, pin.XYZQUATToSE3(expected).homogeneous,
                                       rtol=0, atol=TOL, err_msg=joint.child_name)


def test_sensing_topics_carry_the_sensor_samples(sensed, robot):
    result, flight = sensed
    channels = result.channels
    assert flight.schemas()["/imu"] == "sensor_msgs/msg/Imu"
    assert flight.schemas()["/fix"] == "geometry_msgs/msg/PointStamped"
    assert flight.schemas()["/estimate/odom"] == "nav_msgs/msg/Odometry"
    imu = flight.decoded("/imu")
    assert len(imu) == len(channels["imu_t"]) > 300
    np.testing.assert_allclose([_vector(m.angular_velocity) for m in imu], channels["imu_gyro_B"], rtol=0, atol=TOL)
    np.testing.assert_allclose([_vector(m.linear_acceleration) for m in imu], channels["imu_accel_B"], rtol=0, atol=TOL)
    assert {m.orientation_covariance[0] for m in imu} == {-1.0}  # no orientation estimate (sensor_msgs/Imu)
    imu_parameters = result.meta["parameters"]["sensing"]["imu"]
    for sensor, field in (("gyro", "angular_velocity_covariance"), ("accel", "linear_acceleration_covariance")):
        variance = imu_parameters[sensor]["noise_density"] ** 2 * imu_parameters["rate"]  # a sample's white noise
        assert variance > 0
        np.testing.assert_allclose(getattr(imu[0], field), np.diag([variance] * 3).ravel(), rtol=1e-15, atol=0)
    errors = channels["imu_gyro_B"] - channels["imu_w_true_B"] - channels["imu_gyro_bias_B"]  # the white part
    assert np.var(errors) == pytest.approx(imu[0].angular_velocity_covariance[0], rel=0.1)
    assert {m.header.frame_id for m in imu} == {robot.base_link}
    fixes = flight.topics["/fix"]
    assert len(fixes) == len(channels["fix_t"]) > 5
    np.testing.assert_allclose([_vector(m[2].point) for m in fixes], channels["fix_p_W"], rtol=0, atol=TOL)
    assert [_stamp(m[2].header) for m in fixes] == np.rint(channels["fix_t"] * 1e9).astype(np.int64).tolist()
    assert [m[0] for m in fixes] == np.rint(channels["fix_arrival_t"] * 1e9).astype(np.int64).tolist()  # logged on arrival
    estimate = flight.decoded("/estimate/odom")
    np.testing.assert_allclose([_pose(m.pose.pose) for m in estimate], np.hstack([channels["est_p_W"], channels["est_quat_WB"]]),
                               rtol=0, atol=TOL)
    log_times = [t for _, t in flight.order]
    assert all(a <= b for a, b in zip(log_times, log_times[1:]))


# -- a world flight ----------------------------------------------------------------------------

WORLD_TOPICS = {"/contact/wrench": "geometry_msgs/msg/WrenchStamped", "/world/markers": "visualization_msgs/msg/MarkerArray"}


def _scene(arrays, scene=None) -> dict:
    """What a marker display holds after ``arrays`` (MarkerArrays), as Foxglove's 3D panel and rviz
    keep it: ADD puts a marker under (ns, id), DELETE removes it."""
    scene = {} if scene is None else scene
    for array in arrays:
        for marker in array.markers:
            assert marker.action in (markers.ADD, markers.DELETE)
            if marker.action == markers.ADD:
                scene[(marker.ns, marker.id)] = marker
            else:
                scene.pop((marker.ns, marker.id), None)
    return scene


def _thinned(result, counts, rng) -> SimResult:
    """``result`` with its first ``counts[i]`` logged contacts kept at sample i (the rest NaN) and a
    random contact wrench: contacts that come and go, and a wrench that is not zero."""
    channels = {key: np.array(value, copy=True) for key, value in result.channels.items()}
    for name in ("contact_points_W", "contact_forces_W"):
        values = channels[name]
        values[:, 4:] = np.nan
        values[:, :4] = rng.normal(size=values[:, :4].shape)
        for i, count in enumerate(counts):
            values[i, count:] = np.nan
    channels["contact_force_B"] = rng.normal(size=(len(result), 3)) * 10
    channels["contact_torque_B"] = rng.normal(size=(len(result), 3))
    return SimResult(channels, result.meta)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """0.3 s of pick-and-place: a box resting on a table, a shelf, the ground; the vehicle hovers."""
    from aerialmanip import scenarios

    result = Simulator(scenarios.get("pick-and-place").replace(duration=0.3)).run()
    path = tmp_path_factory.mktemp("world") / "flight.mcap"
    write_mcap(result, path)
    return result, Flight(path)


@pytest.fixture(scope="module")
def world_contacts(world, tmp_path_factory):
    """The world flight with contacts coming and going (:func:`_thinned`), and its file."""
    result, _ = world
    counts = np.resize([4, 4, 2, 0, 0, 3, 4, 1, 0, 4], len(result))
    thinned = _thinned(result, counts, np.random.default_rng(18))
    path = tmp_path_factory.mktemp("world_contacts") / "flight.mcap"
    write_mcap(thinned, path)
    return thinned, counts, Flight(path)


def test_a_world_flight_adds_the_contact_wrench_and_the_scene(world, truth):
    result, flight = world
    assert result.meta["world"]["objects"] == ["box"]
    assert flight.schemas() == {**ONCE, **PER_SAMPLE, **WORLD_TOPICS}
    counts = {channel.topic: flight.summary.statistics.channel_message_counts[channel_id]
              for channel_id, channel in flight.summary.channels.items()}
    assert {topic: counts[topic] for topic in WORLD_TOPICS} == {topic: len(result) for topic in WORLD_TOPICS}
    t_ns = np.rint(result.t * 1e9).astype(np.int64).tolist()
    for topic in WORLD_TOPICS:
        assert [entry[0] for entry in flight.topics[topic]] == t_ns, topic
        assert [entry[1] for entry in flight.topics[topic]] == t_ns, topic
    for array in flight.decoded("/world/markers"):
        assert {_stamp(marker.header) for marker in array.markers} == {_stamp(array.markers[0].header)}
    assert [_stamp(array.markers[0].header) for array in flight.decoded("/world/markers")] == t_ns
    _, without = truth
    assert not set(WORLD_TOPICS) & set(without.schemas())  # no world, none of these topics


def test_the_contact_wrench_is_the_logged_one_in_the_base_link(world, world_contacts, robot):
    for result, flight in (world, world_contacts[::2]):
        wrenches = flight.decoded("/contact/wrench")
        assert {m.header.frame_id for m in wrenches} == {robot.base_link}
        np.testing.assert_allclose([_vector(m.wrench.force) for m in wrenches], result.channels["contact_force_B"], rtol=0, atol=TOL)
        np.testing.assert_allclose([_vector(m.wrench.torque) for m in wrenches], result.channels["contact_torque_B"], rtol=0, atol=TOL)
    assert np.abs(world_contacts[0].channels["contact_torque_B"]).max() > 0.1  # a wrench swapped or dropped would show


def _shape_of(marker) -> tuple:
    return marker.type, _vector(marker.scale)


def test_the_scene_has_the_ground_the_static_objects_and_the_free_box_where_it_was(world):
    result, flight = world
    spec = {obj["name"]: obj for obj in result.meta["parameters"]["world"]["objects"]}
    objects_q = result.channels["objects_q"]
    arrays = flight.decoded("/world/markers")
    for i, array in enumerate(arrays):
        scene = _scene([array])  # each message alone: what a display holds after a seek to it
        for name in ("table", "shelf"):
            marker = scene[(name, 0)]
            assert _shape_of(marker) == (markers.CUBE, spec[name]["size"])
            np.testing.assert_allclose(_pose(marker.pose), spec[name]["p_W"] + [0, 0, 0, 1], rtol=0, atol=TOL)
        box = scene[("box", 0)]
        assert _shape_of(box) == (markers.CUBE, spec["box"]["size"])
        np.testing.assert_allclose(_pose(box.pose), objects_q[i, 0], rtol=0, atol=TOL)
        ground = scene[("ground", 0)]
        assert ground.type == markers.CUBE
        assert ground.pose.position.z + ground.scale.z / 2 == pytest.approx(0.0, abs=TOL)  # the top face is the plane z = 0
        np.testing.assert_allclose(_pose(ground.pose)[3:], [0, 0, 0, 1], rtol=0, atol=TOL)
        reach = max(np.abs(result.q[:, :2]).max(), 1.5)  # the flight, the table at x = 1 and the shelf at y = 2
        assert min(ground.scale.x, ground.scale.y) / 2 >= reach + 1.0
        for marker in array.markers:
            assert marker.header.frame_id == "world" and not marker.frame_locked
            assert (marker.lifetime.sec, marker.lifetime.nanosec) == (0, 0)
            assert 0 < marker.color.a <= 1


def test_contact_points_and_force_arrows_come_and_go_with_the_contacts(world, world_contacts):
    result, _ = world
    assert np.isfinite(result.channels["contact_points_W"][:, :, 0]).sum(axis=1).min() == 4  # the box's four corners on the table
    thinned, counts, flight = world_contacts
    points_W, forces_W = thinned.channels["contact_points_W"], thinned.channels["contact_forces_W"]
    arrays = flight.decoded("/world/markers")
    played = {}
    for i, (array, count) in enumerate(zip(arrays, counts)):
        for scene in (_scene([array], played), _scene([array])):  # played from the start, and after a seek to i
            contacts = {key: marker for key, marker in scene.items() if key[0].startswith("contact_")}
            expected = ({("contact_points", 0)} if count else set()) | {("contact_forces", k) for k in range(count)}
            assert set(contacts) == expected, i
            assert {"ground", "table", "shelf", "box"} <= {key[0] for key in scene}
            if not count:
                continue
            spheres = contacts[("contact_points", 0)]
            assert spheres.type == markers.SPHERE_LIST
            np.testing.assert_allclose([_vector(p) for p in spheres.points], points_W[i, :count], rtol=0, atol=TOL)
            for k in range(count):
                arrow = contacts[("contact_forces", k)]
                assert arrow.type == markers.ARROW and len(arrow.points) == 2
                np.testing.assert_allclose(_vector(arrow.points[0]), points_W[i, k], rtol=0, atol=TOL)
                np.testing.assert_allclose(_vector(arrow.points[1]), points_W[i, k] + markers.FORCE_SCALE * forces_W[i, k],
                                           rtol=0, atol=TOL)
    assert sorted(set(counts.tolist())) == [0, 1, 2, 3, 4]


def test_a_tilted_ground_is_drawn_along_its_normal():
    from aerialmanip.frames import rotation_from_quat_xyzw
    from aerialmanip.world import Ground

    ground = Ground(height=0.3, normal=(0.2, -0.1, 1.0))
    pose = markers._ground_pose(ground)
    n = np.array(ground.normal)
    np.testing.assert_allclose(rotation_from_quat_xyzw(pose[3:]) @ [0, 0, 1], n, rtol=0, atol=TOL)
    top = pose[:3] + markers.GROUND_THICKNESS / 2 * n  # the top face's centre lies on the plane n . p = offset
    assert n @ top == pytest.approx(ground.offset, abs=TOL)


# -- the encoding ------------------------------------------------------------------------------


def test_definitions_are_rosbag2_ros2msg_with_every_dependency(truth, world):
    schemas = [schema for _, flight in (truth, world) for schema in flight.summary.schemas.values()]
    assert "visualization_msgs/msg/MarkerArray" in {schema.name for schema in schemas}
    for schema in schemas:
        if schema.encoding != "ros2msg":
            continue
        text = schema.data.decode()
        parts = re.split(r"^={80}\nMSG: (\S+)\n", text, flags=re.MULTILINE)
        assert parts[0].rstrip("\n") == ros2.MSG_DEFINITIONS[schema.name].rstrip("\n")
        names = parts[1::2]
        assert len(names) == len(set(names)), schema.name
        for name, body in zip(names, parts[2::2]):
            assert re.fullmatch(r"\w+/msg/\w+", name)
            assert body.rstrip("\n") == ros2.MSG_DEFINITIONS[name].rstrip("\n")
        needed, stack = set(), [schema.name]
        while stack:
            for dependency in ros2.dependencies(stack.pop()):
                if dependency not in needed:
                    needed.add(dependency)
                    stack.append(dependency)
        assert set(names) == needed, schema.name
    header = ros2.MSG_DEFINITIONS["std_msgs/msg/Header"]
    assert "builtin_interfaces/Time stamp" in header and "string frame_id" in header
    assert "float64 w 1" in ros2.MSG_DEFINITIONS["geometry_msgs/msg/Quaternion"]


def test_every_message_reencodes_byte_for_byte_with_mcap_ros2(truth, sensed, world, world_contacts):
    for _, flight in (truth, sensed, world, world_contacts[::2]):
        for topic, entries in flight.topics.items():
            schema = entries[0][4]
            if schema.encoding != "ros2msg":
                continue
            encode = serialize_dynamic(schema.name, schema.data.decode())[schema.name]
            for _, _, decoded, raw, _, _ in entries[:: max(1, len(entries) // 25)]:
                assert encode(decoded) == raw, topic


def _with_mcap_writer(stream, channels, profile, library, metadata, chunk_size):
    """The reference: the same channels through mcap.writer.Writer, message by message, in log-time order."""
    from mcap.writer import Writer

    writer = Writer(stream, chunk_size=chunk_size)
    writer.start(profile=profile, library=library)
    schema_ids, channel_ids = {}, []
    for channel in channels:
        key = (channel.schema_name, channel.schema_encoding, channel.schema_data)
        if key not in schema_ids:
            schema_ids[key] = writer.register_schema(channel.schema_name, channel.schema_encoding, channel.schema_data)
        channel_ids.append(writer.register_channel(channel.topic, channel.message_encoding, schema_ids[key], channel.metadata))
    messages = []
    for k, channel in enumerate(channels):
        payloads = [bytes(p) for p in channel.payloads]
        messages += [(int(t), k, i, payloads[i]) for i, t in enumerate(channel.log_ns)]
    for t, k, i, data in sorted(messages):
        writer.add_message(channel_ids[k], t, data, t, i)
    for name, data in metadata.items():
        writer.add_metadata(name, data)
    writer.finish()


@pytest.mark.parametrize("chunk_size", [1024 * 1024, 20_000, 333])
def test_the_bulk_container_is_byte_for_byte_mcaps_writer(truth, sensed, world_contacts, robot, chunk_size, monkeypatch):
    """Chunks of 1 MiB (one chunk here), and small ones: many chunks, a chunk closed by its last message."""
    import io

    from aerialmanip.export import container
    from aerialmanip.export.mcap_file import container_channels, flight_streams

    monkeypatch.setattr(container, "CHUNK_SIZE", chunk_size)
    monkeypatch.setattr(container._chunk_bounds, "__defaults__", (chunk_size,))
    for result, _ in (truth, sensed, world_contacts[::2]):  # the world's markers: messages of varying sizes
        channels = container_channels(flight_streams(result, robot))
        metadata = {"aerialmanip": {"scenario": "x", "version": "1"}, "second": {}}
        ours, theirs = io.BytesIO(), io.BytesIO()
        container.write_container(ours, channels, "ros2", "test", metadata)
        _with_mcap_writer(theirs, channels, "ros2", "test", metadata, chunk_size)
        assert ours.getvalue() == theirs.getvalue()
        with_chunks = make_reader(io.BytesIO(ours.getvalue())).get_summary().statistics.chunk_count
        assert (with_chunks == 1) == (chunk_size == 1024 * 1024)


def test_the_bulk_container_closes_chunks_where_the_writer_does(monkeypatch):
    """Chunk sizes around the data's size: the last message closes its chunk, or the chunk stays open to the end."""
    import io

    from aerialmanip.export import container

    rng = np.random.default_rng(5)
    channels = [
        container.Channel("/a", "cdr", "std_msgs/msg/String", "ros2msg", b"string data", {"k": "v"},
                          rng.integers(0, 255, size=(7, 40), dtype=np.uint8), np.arange(7) * 10),
        container.Channel("/b", "json", "B", "jsonschema", b"{}", {}, [b"{}", b'{"x": 1}', b"[]"], np.array([5, 10, 70])),
    ]
    metadata_after_last_chunk = set()
    for chunk_size in range(400, 1000, 3):
        monkeypatch.setattr(container._chunk_bounds, "__defaults__", (chunk_size,))
        ours, theirs = io.BytesIO(), io.BytesIO()
        container.write_container(ours, channels, "", "t", {"m": {"a": "b"}})
        _with_mcap_writer(theirs, channels, "", "t", {"m": {"a": "b"}}, chunk_size)
        assert ours.getvalue() == theirs.getvalue(), chunk_size
        summary = make_reader(io.BytesIO(ours.getvalue())).get_summary()
        metadata_after_last_chunk.add(summary.metadata_indexes[0].offset > summary.chunk_indexes[-1].chunk_start_offset)
    assert metadata_after_last_chunk == {True, False}  # the last chunk closed by its last message, and left open


def test_a_layout_fills_stamps_and_blocks_column_by_column():
    layout = ros2.CdrLayout().header("world").float64s("point", 3)
    rows = layout.fill([1_500_000_001, 2_000_000_000], point=[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    from mcap_ros2._dynamic import generate_dynamic

    decode = generate_dynamic("geometry_msgs/msg/PointStamped", ros2.complete_definition("geometry_msgs/msg/PointStamped"))
    first, second = (decode["geometry_msgs/msg/PointStamped"](row.tobytes()) for row in rows)
    assert (first.header.stamp.sec, first.header.stamp.nanosec, first.header.frame_id) == (1, 500_000_001, "world")
    assert (second.point.x, second.point.y, second.point.z) == (4.0, 5.0, 6.0)
    with pytest.raises(ValueError, match="point"):
        layout.fill([0])


# -- the command line --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def saved_result(truth, tmp_path_factory):
    result, _ = truth
    folder = tmp_path_factory.mktemp("saved")
    result.save(folder / "result.npz")
    return folder / "result.npz"


def test_export_writes_the_file_the_api_writes(saved_result, truth, tmp_path, capsys):
    _, flight = truth
    out = tmp_path / "out.mcap"
    assert main(["export", str(saved_result), "--mcap", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    exported = Flight(out)
    assert exported.schemas() == flight.schemas()
    for topic in PER_SAMPLE:
        assert [entry[3] for entry in exported.topics[topic]] == [entry[3] for entry in flight.topics[topic]], topic
    assert not list(tmp_path.glob("*.partial"))


@pytest.mark.parametrize("arguments, message", [
    (["{missing}", "--mcap", "{out}"], "no such result file"),
    (["{result}", "--mcap", "{tmp}/no/such/folder/x.mcap"], "does not exist"),
    (["{result}"], "--mcap"),
    (["{result}", "--mcap", "{out}", "--robot", "borinot"], "but borinot"),
])
def test_export_refuses_bad_input_in_one_line(saved_result, tmp_path, capsys, arguments, message):
    values = {"missing": tmp_path / "none.npz", "out": tmp_path / "o.mcap", "result": saved_result, "tmp": tmp_path}
    assert main(["export"] + [a.format(**values) for a in arguments]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "o.mcap").exists()


def test_without_the_mcap_package_export_says_how_to_install_it(saved_result, tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "mcap.writer", None)  # import mcap.writer raises ImportError
    assert main(["export", str(saved_result), "--mcap", str(tmp_path / "o.mcap")]) == 2
    err = capsys.readouterr().err.strip()
    assert 'pip install "aerialmanip[mcap]"' in err and len(err.splitlines()) == 1


def test_simulate_mcap_writes_flight_mcap_beside_the_result(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "thesis-4.1", "--duration", "0.2", "--no-plots", "--quiet", "--mcap", "--out", str(out)]) == 0
    assert f"wrote {out / 'flight.mcap'}" in capsys.readouterr().out
    result = SimResult.load(out / "result.npz")
    flight = Flight(out / "flight.mcap")
    np.testing.assert_allclose([_pose(m.pose.pose) for m in flight.decoded("/odom")], result.q[:, :7], rtol=0, atol=TOL)
    assert flight.decoded("/aerialmanip/summary")[0] == json.loads((out / "summary.json").read_text().replace("NaN", "null"))


def test_a_teleop_recording_writes_flight_mcap(tmp_path, robot):
    from aerialmanip.live.commands import Setpoint
    from aerialmanip.live.session import SessionCore, live_scenario

    core = SessionCore(live_scenario(), robot=robot)
    core.handle("ws:1", Setpoint(velocity_W=(0.3, 0.0, 0.1), source="keyboard"))
    for _ in range(50):
        core.advance(0.004)
    out = core.save(tmp_path / "rec", "test over", mcap=True)
    result = SimResult.load(out / "result.npz")
    flight = Flight(out / "flight.mcap")
    assert len(flight.topics["/odom"]) == len(result) > 10
    np.testing.assert_allclose([_pose(m.pose.pose) for m in flight.decoded("/odom")], result.q[:, :7], rtol=0, atol=TOL)
    assert flight.metadata["aerialmanip"]["status"] == "completed"
    assert not (core.save(tmp_path / "plain") / "flight.mcap").exists()


def test_teleop_mcap_writes_the_session_when_it_stops(tmp_path):
    """The command line's flag reaches the session's own process, which writes the file when it saves."""
    import signal
    import subprocess
    import sys
    import time

    record = tmp_path / "session"
    process = subprocess.Popen([sys.executable, "-m", "aerialmanip.cli", "teleop", "--port", "0", "--record", str(record), "--mcap"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline, flying = time.monotonic() + 120, False  # a hang guard: the session starts in a few seconds
        while not flying and time.monotonic() < deadline:
            flying = "flying" in process.stdout.readline()
        assert flying, "teleop did not start"
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, err
    result = SimResult.load(record / "result.npz")
    flight = Flight(record / "flight.mcap")
    assert len(flight.topics["/odom"]) == len(result) >= 1
    np.testing.assert_allclose([_pose(m.pose.pose) for m in flight.decoded("/odom")], result.q[:, :7], rtol=0, atol=TOL)


SWEEP = """
name = "pickup"
scenario = "arm-sweep"
vehicles = 2
duration = 0.3
[base]
events = [{type = "payload", time = 0.1, mass = 0.1}]
[[parameters]]
path = "events[0].mass"
values = [0.05, 0.2]
"""


def test_sweep_export_mcap_flies_the_exported_vehicle(tmp_path, capsys):
    from aerialmanip.scenarios.files import load_scenario_file

    spec, out = tmp_path / "pickup.toml", tmp_path / "sweep"
    spec.write_text(SWEEP)
    assert main(["sweep", str(spec), "--export", "1", "--mcap", "--out", str(out)]) == 0
    assert f"wrote {out / 'vehicle_1.mcap'}" in capsys.readouterr().out
    alone = Simulator(load_scenario_file(out / "vehicle_1.json")).run()
    assert alone.payload_mass[-1] == 0.2
    flight = Flight(out / "vehicle_1.mcap")
    np.testing.assert_allclose([_pose(m.pose.pose) for m in flight.decoded("/odom")], alone.q[:, :7], rtol=0, atol=TOL)
    np.testing.assert_allclose([_vector(m.wrench.force) for m in flight.decoded("/arm_reaction/true")], alone.f_arm_B,
                               rtol=0, atol=TOL)
    assert main(["sweep", str(spec), "--mcap", "--out", str(out)]) == 2
    assert "add --export K" in capsys.readouterr().err


# -- the Foxglove layout -----------------------------------------------------------------------


def _resolve(message, path: str):
    for name, index in re.findall(r"\.?(\w+)(?:\[(\d+)\])?", path):
        message = getattr(message, name)
        if index:
            message = message[int(index)]
    return message


def test_the_foxglove_layout_plots_fields_the_file_has(truth):
    _, flight = truth
    layout = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text())
    panels = layout["configById"]

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)
    paths = [p["value"] for config in panels.values() for p in config.get("paths", [])]
    assert len(paths) >= 20
    for path in paths:
        topic = next(t for t in sorted(flight.topics, key=len, reverse=True) if path.startswith(t + "."))
        value = _resolve(flight.decoded(topic)[-1], path[len(topic) + 1:])
        assert isinstance(value, float), path
    three_d = panels["3D!flight"]
    assert three_d["followTf"] == "base_link" and three_d["layers"]["robot"]["topic"] == "/robot_description"
    assert panels["RawMessages!summary"]["topicPath"] in flight.topics
