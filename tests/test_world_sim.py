"""The robot in the world (issue 20, part 2): its feet and tool tip touch the ground and objects,
the gripper holds and releases, the landed state is a fact of contact, the logs and the
summary carry the contact's truth.  Analytic checks with explicit tolerances; simulated time only."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import aerialmanip
from aerialmanip import scenarios
from aerialmanip.errors import ConfigError
from aerialmanip.sim.scenario import Grip, InitialState, References, Release, Scenario
from aerialmanip.sim.simulator import Simulator
from aerialmanip.sim.summary import summarize
from aerialmanip.scenarios.world import STANDING_HEIGHT, STOWED, WORLD_SIM, _over
from aerialmanip.trajectories import Constant, Transition, Waypoints
from aerialmanip.world import World, WorldObject
from aerialmanip.world.plant import WorldPlant

G = 9.81


@pytest.fixture(scope="module")
def robot():
    return aerialmanip.load()


def test_the_vehicle_standing_on_its_feet_carries_its_whole_weight_on_them(robot):
    """No thrust, the arm held stowed by its gravity torque: the four feet carry m g (0.5 %)."""
    plant = WorldPlant(robot, World(), robot.model.copy())
    q = robot.configuration(p_WB=(0.0, 0.0, STANDING_HEIGHT + 0.002), q_arm=STOWED)
    v = np.zeros(robot.nv)
    data = robot.model.createData()
    for _ in range(1500):  # 0.75 s: drop 2 mm, settle
        tau = np.zeros(robot.nv)
        tau[6:] = pin.computeGeneralizedGravity(robot.model, data, q)[6:]
        q, v, _ = plant.step(q, v, tau, None, 5e-4)
    weight = robot.total_mass * G
    assert plant.support_force() == pytest.approx(weight, rel=5e-3)
    force_W, _ = plant.contact_wrench_W(q[:3])
    assert force_W == pytest.approx([0.0, 0.0, weight], abs=5e-3 * weight)
    assert len(plant.last_contacts.pairs) == 4 and set(b for _, b in plant.last_contacts.bodies) == {
        "base_link_0", "base_link_1", "base_link_2", "base_link_3"}
    assert q[2] == pytest.approx(STANDING_HEIGHT, abs=1e-5)  # the feet's spheres on the plane, no sinking
    assert plant.landed


@pytest.fixture(scope="module")
def takeoff():
    sim = Simulator(scenarios.get("ground-takeoff"))
    sim.run()
    return sim.result()


def test_ground_takeoff_leaves_the_ground_flies_and_lands_on_its_feet(takeoff):
    c, t = takeoff.channels, takeoff.t
    assert takeoff.meta["status"] == "completed"
    at = lambda time: int(np.searchsorted(t, time))  # noqa: E731
    assert not c["landed"][at(5.0):at(9.0)].any()
    assert c["q"][at(7.0), 2] == pytest.approx(1.5, abs=0.02)
    assert c["landed"][at(13.5):].all()  # down again, standing on its feet
    assert c["q"][-1, 2] == pytest.approx(STANDING_HEIGHT, abs=2e-3)
    assert np.allclose(c["contact_force_W"][at(5.0):at(9.0)], 0.0)
    summary = summarize(takeoff)
    assert summary["landed_final"] and summary["landing_impact_force_N"] > 0.1 * 2.7 * G
    assert summary["landing_impact_force_N"] == pytest.approx(np.max(c["support_force"][at(9.0):]))


def test_on_the_ground_the_force_observer_estimates_the_arm_reaction_plus_the_contact(takeoff):
    """Standing, the feet's push is a disturbance on the base: the observer's F_hat follows
    F_true + f_contact / m_B (what summary.json compares it against), not F_true alone."""
    c, t = takeoff.channels, takeoff.t
    m_B = takeoff.meta["robot"]["base_mass"]
    last = t >= 13.5
    total = c["F_true_W"][last] + c["contact_force_W"][last] / m_B
    assert np.max(np.linalg.norm(c["contact_force_W"][last], axis=1)) > 2.0  # the feet carry a part of the weight
    # the support still grows as the controller settles, and the observer lags a ramp by its
    # time constant: its error to the whole disturbance is well under its error to the arm's alone
    to_total = np.linalg.norm(c["F_hat_W"][last] - total, axis=1)
    to_arm = np.linalg.norm(c["F_hat_W"][last] - c["F_true_W"][last], axis=1)
    assert np.max(to_total) < 0.35 and np.mean(to_total) < 0.5 * np.mean(to_arm)


def _carry_and_drop() -> Scenario:
    """Grip the box off a table, climb, hover and let it go 0.6 m over the floor."""
    table_top, edge = 0.4, 0.06
    grasp_at = _over((1.0, 0.0), table_top + edge + 0.016)
    position = Waypoints((grasp_at[0], grasp_at[1], 1.0), (
        Transition(0.5, 2.5, grasp_at),
        Transition(3.5, 5.5, (grasp_at[0], grasp_at[1], 1.2)),
        Transition(6.0, 8.0, (grasp_at[0] - 0.6, grasp_at[1], 1.2)),
    ))
    table = WorldObject("table", "box", size=(0.6, 0.6, table_top), p_W=(1.0, 0.0, table_top / 2))
    box = WorldObject("box", "box", size=(edge,) * 3, p_W=(1.0, 0.0, table_top + edge / 2), mass=0.15, graspable=True,
                      friction=0.6)
    return Scenario(name="carry-and-drop", duration=10.5, references=References(position=position, arm=Constant((0.0, 0.0))),
                    initial=InitialState(p_WB=(grasp_at[0], grasp_at[1], 1.0)), events=(Grip(3.0), Release(9.0)),
                    controller="se3", sim=WORLD_SIM, transient=1.0, world=World(objects=(table, box)))


@pytest.fixture(scope="module")
def drop(robot):
    sim = Simulator(_carry_and_drop(), robot=robot)
    sim.run()
    return sim.result()


def _tip_poses(robot, q_log):
    data = robot.model.createData()
    frame = robot.model.getFrameId(robot.ee_frame_name)
    poses = []
    for q in q_log:
        pin.framesForwardKinematics(robot.model, data, q)
        poses.append(data.oMf[frame].copy())
    return poses


def test_a_gripped_box_stays_at_its_grasp_pose_while_carried(robot, drop):
    c, t = drop.channels, drop.t
    assert drop.meta["world"]["grasps"] == [{"t": 3.0, "kind": "grip", "object": "box"},
                                            {"t": 9.0, "kind": "release", "object": "box"}]
    held = (t > 3.0) & (t < 9.0)
    assert (c["held"][held] == 0).all() and (c["held"][t > 9.0] == -1).all()
    relative = [tip.actInv(pin.XYZQUATToSE3(q_box)) for tip, q_box in zip(_tip_poses(robot, c["q"][held]), c["objects_q"][held, 0])]
    offsets = np.array([pose.translation for pose in relative])
    assert np.max(np.linalg.norm(offsets - offsets[0], axis=1)) < 1e-3
    assert offsets[0] == pytest.approx([0.0, 0.0, -0.046], abs=0.01)  # the box's centre just below the tip's pad
    assert c["objects_q"][t.searchsorted(7.9), 0, 2] > 0.85  # carried up and away, 0.6 m off the table
    assert c["payload_mass"][held].max() == 0.0  # a grasp is not a scheduled payload: payload_mass is the thesis's


def test_a_released_box_falls_as_a_ballistic_body_and_lands_where_physics_says(drop):
    c, t = drop.channels, drop.t
    i = int(np.searchsorted(t, 9.0)) + 1  # the first sample after the release
    p0 = c["objects_q"][i, 0, :3]
    R0 = pin.XYZQUATToSE3(c["objects_q"][i, 0]).rotation
    v0 = R0 @ c["objects_v"][i, 0, :3]
    assert np.linalg.norm(v0[:2]) < 0.02 and -0.1 < v0[2] < 0.0  # let go at hover, falling for a sample
    bottom = p0[2] - 0.03
    fall = (v0[2] + math.sqrt(v0[2] ** 2 + 2 * G * bottom)) / G
    expected_xy = p0[:2] + v0[:2] * fall
    landed = i + int(np.argmax(c["objects_q"][i:, 0, 2] < 0.03 + 2e-3))
    assert t[landed] - t[i] == pytest.approx(fall, abs=0.012)  # two log samples
    assert c["objects_q"][-1, 0, :2] == pytest.approx(expected_xy, abs=5e-3)
    assert c["objects_q"][-1, 0, 2] == pytest.approx(0.03, abs=1e-4)  # resting on the ground


def test_pick_and_place_sets_the_box_on_the_shelf():
    result = Simulator(scenarios.get("pick-and-place").replace(duration=18.0))
    result.run()
    summary = summarize(result.result())
    placement = summary["placements"]["box"]
    assert placement["placement_error_m"] < 5e-3 and placement["placed_at_s"] < 17.0
    assert [grasp["object"] for grasp in summary["grasps"]] == ["box", "box"]


def test_a_grip_with_nothing_in_reach_holds_nothing(robot):
    box = WorldObject("box", "box", size=(0.06,) * 3, p_W=(2.0, 0.0, 0.03), mass=0.15, graspable=True)
    scenario = Scenario(name="reach", duration=0.2, references=References(position=Constant((0.0, 0.0, 1.0))),
                        initial=InitialState(p_WB=(0.0, 0.0, 1.0)), events=(Grip(0.1),), controller="se3",
                        sim=WORLD_SIM, world=World(objects=(box,)))
    sim = Simulator(scenario, robot=robot)
    sim.run()
    result = sim.result()
    assert result.meta["world"]["grasps"] == [{"t": 0.1, "kind": "grip", "object": None}]
    assert (result.channels["held"] == -1).all()


def test_a_contact_the_solver_cannot_resolve_ends_the_run_diverged_naming_the_bodies(robot, monkeypatch):
    from aerialmanip.world.contact import ContactSolver

    real = ContactSolver._impulses_for

    def poisoned(self, data, delassus, g, warm):
        lam, used, iterations, converged = real(self, data, delassus, g, warm)
        return lam * np.nan, used, iterations, converged

    monkeypatch.setattr(ContactSolver, "_impulses_for", poisoned)
    scenario = scenarios.get("ground-takeoff").replace(  # 5 cm up: it flies, then its feet touch
        duration=0.5, initial=InitialState(p_WB=(0.0, 0.0, STANDING_HEIGHT + 0.05), q_arm=STOWED))
    sim = Simulator(scenario, robot=robot)
    sim.run()
    result = sim.result()
    assert result.meta["status"] == "diverged"
    assert "contact not resolved (non-finite impulses) between ground and base_link_" in result.meta["message"]
    assert len(result) >= 10 and np.isfinite(result.q).all()  # what was computed before is kept


def test_grip_events_need_a_world_and_world_scenarios_read_from_a_file(tmp_path):
    with pytest.raises(ConfigError, match="a grip event needs a \\[world\\] table"):
        Scenario(name="x", duration=1.0, references=References(position=Constant((0, 0, 1))), events=(Grip(0.5),))
    from aerialmanip.scenarios.files import load_scenario_file, scenario_file_dict, write_scenario_file

    path = tmp_path / "pick.toml"
    path.write_text('''name = "pick"
duration = 2.0
controller = "se3"
[references.position]
type = "constant"
values = [0.0, 0.0, 1.0]
[world]
capture_distance = 0.03
[[world.objects]]
name = "cup"
shape = "cylinder"
radius = 0.03
length = 0.1
p_W = [0.5, 0.0, 0.05]
mass = 0.2
graspable = true
[[events]]
type = "grip"
time = 1.0
''')
    scenario = load_scenario_file(path)
    assert scenario.world.capture_distance == 0.03 and scenario.world.objects[0].graspable
    assert scenario.events == (Grip(1.0),)
    again = load_scenario_file(write_scenario_file(scenario, tmp_path / "again.json"))
    assert again == scenario and scenario_file_dict(again)["world"]["objects"][0]["name"] == "cup"
    path.write_text(path.read_text().replace("radius = 0.03", "radius = -0.03"))
    with pytest.raises(ConfigError) as error:
        load_scenario_file(path)
    assert str(error.value).count("\n") == 0 and "world.objects.cup.radius" in str(error.value) and "-0.03" in str(error.value)


def test_a_sweep_varies_world_parameters_and_says_its_vehicles_fly_one_at_a_time(tmp_path, capsys):
    from aerialmanip.sweep import load_spec, make_vehicles, run_vehicles

    spec_path = tmp_path / "box.toml"
    spec_path.write_text('''name = "box-mass"
scenario = "pick-and-place"
vehicles = 4
duration = 0.3
[[parameters]]
path = "world.objects[2].mass"
values = [0.1, 0.3]
[[parameters]]
path = "world.ground.friction"
values = [0.4, 0.8]
''')
    spec = load_spec(str(spec_path))
    vehicles = make_vehicles(spec)
    assert [v.checked.world.objects[2].mass for v in vehicles] == [0.1, 0.1, 0.3, 0.3]  # the grid's product
    assert [v.checked.world.ground.friction for v in vehicles] == [0.4, 0.8, 0.4, 0.8]
    capsys.readouterr()
    rows = run_vehicles(vehicles)
    assert [row["status"] for row in rows] == ["completed"] * 4
    assert "placements_box_placement_error_m" in rows[0] and rows[0]["world.objects[2].mass"] == 0.1
    notices = [line for line in capsys.readouterr().err.splitlines() if line.startswith("sweep:")]
    assert notices == ["sweep: 4 of 4 vehicles fly one at a time (a world with contact; "
                       "a batch steps compiled stacks on the truth in empty space)"]



@pytest.fixture(scope="module")
def push(robot):
    sim = Simulator(scenarios.get("wall-push"), robot=robot)
    sim.run()
    return sim.result()


def test_wall_push_holds_the_commanded_force_on_the_wall(push):
    """The admittance loop on the force observer's estimate: once ramped in, the true
    contact force settles on the 2 N command; out of the window, the tip leaves the wall."""
    c, t = push.channels, push.t
    assert push.meta["status"] == "completed"
    pushed = -c["contact_force_W"][:, 0]
    settled = (t >= 8.0) & (t < 12.0)
    assert np.max(np.abs(pushed[settled] - 2.0)) < 0.1
    assert np.all(c["contact_count"][(t > 13.5)] == 0) and np.all(c["contact_count"][t < 5.0] == 0)
    summary = summarize(push)
    assert summary["push_force_rmse_N"] < 0.3 and abs(summary["push_force_final_error_N"]) < 0.02
    assert summary["push_force_estimate_rmse_N"] < 0.2


def test_the_force_observer_follows_the_wall_force_with_its_own_second_order_response(push):
    """docs/observers.md: the estimate obeys F_hat'' + K_ve F_hat' + K_F F_hat = K_F F, F the
    whole disturbance (the arm's reaction plus the contact force, per unit mass): with the
    default K_ve = 10 1/s, K_F = 25 1/s^2 a double pole at -5 rad/s (time constant 0.2 s,
    1 % settling 1.3 s).  Filtering the true disturbance along the wall's normal through
    that response gives the logged estimate, to 2 % of the push (0.04 N), from the contact's
    first second on (the impact at the touch is shorter than a log sample: the log cannot
    carry it into the filter)."""
    c, t = push.channels, push.t
    gains = push.meta["gains"]["force_observer"]
    K_ve, K_F = gains["K_ve"][0], gains["K_F"][0]
    assert (K_ve, K_F) == (10.0, 25.0)
    m_B = push.meta["robot"]["base_mass"]
    disturbance = c["F_true_W"][:, 0] + c["contact_force_W"][:, 0] / m_B
    start = int(np.searchsorted(t, 7.0))
    F = c["F_hat_W"][start, 0]
    dF = (c["F_hat_W"][start + 1, 0] - c["F_hat_W"][start - 1, 0]) / (t[start + 1] - t[start - 1])
    predicted = [F]
    for k in range(start, len(t) - 1):  # the linear response, stepped finely between log samples
        h, steps = t[k + 1] - t[k], 20
        for _ in range(steps):
            ddF = K_F * (disturbance[k] - F) - K_ve * dF
            dF += ddF * h / steps
            F += dF * h / steps
        predicted.append(F)
    predicted = np.array(predicted) * m_B
    window = slice(0, int(np.searchsorted(t, 12.0)) - start)
    assert np.max(np.abs(predicted[window] - c["F_hat_W"][start:, 0][window] * m_B)) < 0.04
