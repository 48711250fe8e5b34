"""The thesis's figures (aerialmanip.plots) from a synthetic SimResult, and draw_vehicle."""

from __future__ import annotations

import ast
import importlib.util
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import aerialmanip
from aerialmanip import frames, plots
from aerialmanip.sim.result import REQUIRED_KEYS, SimResult

ROOT = Path(__file__).resolve().parent.parent
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


# -- a synthetic run: every channel from simple analytic functions --------------------------------------
def _smoothstep(t, start, end):
    s = np.clip((t - start) / (end - start), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def synthetic_channels(duration: float = 14.0, dt: float = 0.01) -> dict[str, np.ndarray]:
    """Take-off to 3 m, an arm swing (40 deg, 30 deg and back), a 0.1 kg payload at t = 10 s.

    Estimates are truth plus a decaying error; v_B is exactly R_WB^T dp_W/dt, so the
    world velocity the figure shows must be ``dp_W`` (kept as ``_dp_W`` for the tests).
    """
    t = np.arange(0.0, duration + dt / 2, dt)
    n = len(t)
    tau = 0.8
    z = 3.0 * (1.0 - np.exp(-t / tau) * (1.0 + t / tau))
    dz = 3.0 * t / tau**2 * np.exp(-t / tau)
    p_W = np.column_stack((0.4 * np.sin(0.3 * t), 0.3 * (1.0 - np.cos(0.3 * t)), z))
    dp_W = np.column_stack((0.12 * np.cos(0.3 * t), 0.09 * np.sin(0.3 * t), dz))
    rpy = np.column_stack((0.25 * np.sin(0.7 * t), 0.15 * np.sin(0.4 * t + 0.5), 0.1 * t))
    rotations = [pin.rpy.rpyToMatrix(*angles) for angles in rpy]
    quats = np.array([frames.quat_xyzw_from_rotation(R) for R in rotations])
    v_B = np.array([R.T @ dp for R, dp in zip(rotations, dp_W)])
    w_B = np.column_stack((0.05 * np.sin(np.pi * t), -0.05 * np.cos(np.pi * t), np.zeros(n)))
    q_arm_ref = np.column_stack((np.radians(40) * (_smoothstep(t, 4, 5) - _smoothstep(t, 10, 11)),
                                 np.radians(30) * (_smoothstep(t, 7, 8) - _smoothstep(t, 11, 12))))
    q_arm = np.column_stack([np.interp(t - 0.15, t, q_arm_ref[:, j]) for j in range(2)])
    dq_arm = np.gradient(q_arm, dt, axis=0)
    payload = np.where(t >= 10.0 - 1e-9, 0.1, 0.0)
    decay = np.exp(-t / 0.7)[:, None]
    F_true = np.column_stack((0.3 * np.sin(q_arm[:, 0]), np.zeros(n), -0.8 - 4.0 * payload))
    T_true = np.column_stack((np.zeros(n), -2.0 * np.sin(q_arm[:, 0] + q_arm[:, 1]), np.zeros(n)))
    thrust = 2.7 * 9.81 + 3.0 * np.exp(-t) + 9.81 * payload
    differential = 0.4 * np.column_stack((np.sin(t), -np.sin(t), np.cos(t), -np.cos(t)))
    rotor_saturated = ((t >= 0.0) & (t < 0.3)) | ((t >= 10.0) & (t < 10.05))
    arm_saturated = (t >= 4.4) & (t < 4.5)
    return {
        "t": t,
        "q": np.column_stack((p_W, quats, q_arm)),
        "v": np.column_stack((v_B, w_B, dq_arm)),
        "p_ref_W": np.tile([0.0, 0.0, 3.0], (n, 1)),
        "q_arm_ref": q_arm_ref,
        "w_ref_B": np.column_stack((0.05 * np.sin(np.pi * t), -0.05 * np.cos(np.pi * t), np.zeros(n))),
        "thrust": thrust,
        "torque_B": 0.01 * np.column_stack((np.sin(t), np.cos(t), np.zeros(n))),
        "tau_arm": np.column_stack((0.12 * np.sin(q_arm[:, 0]), 0.05 * np.sin(q_arm[:, 0] + q_arm[:, 1]))),
        "rotor_thrusts": thrust[:, None] / 4.0 + differential,
        "F_hat_W": F_true + decay * np.array([0.5, -0.3, 1.0]),
        "F_true_W": F_true,
        "T_hat_B": T_true + decay * np.array([0.8, -0.5, 0.2]),
        "T_true_B": T_true,
        "v_hat_W": dp_W + decay * np.array([0.2, 0.1, -0.3]),
        "w_hat_B": w_B + decay * np.array([0.02, -0.03, 0.01]),
        "f_arm_B": np.column_stack((np.zeros(n), np.zeros(n), -(0.2 + payload) * 9.81)),
        "tau_arm_B": np.zeros((n, 3)),  # an all-zero channel
        "payload_mass": payload,
        "rotor_saturated": rotor_saturated,
        "arm_saturated": arm_saturated,
        "_dp_W": dp_W,
    }


def make_result(n: int | None = None, status: str = "completed", message: str = "") -> SimResult:
    """The synthetic run, optionally cut to its first n samples, with the given exit status."""
    channels = synthetic_channels()
    channels.pop("_dp_W")
    if n is not None:
        channels = {key: value[:n] for key, value in channels.items()}
    meta = {"scenario": "synthetic-4.1", "parameters": {"transient": 2.0, "controller": "thesis"},
            "status": status, "message": message}
    return SimResult(channels, meta)


@pytest.fixture(scope="module")
def result() -> SimResult:
    return make_result()


@pytest.fixture(scope="module")
def iris() -> aerialmanip.Robot:
    return aerialmanip.load("iris")


def _line(fig_or_ax, gid: str):
    axes = fig_or_ax.axes if isinstance(fig_or_ax, Figure) else [fig_or_ax]
    found = [line for ax in axes for line in ax.get_lines() if line.get_gid() == gid]
    assert len(found) == 1, f"expected one line with gid {gid!r}, found {len(found)}"
    return found[0]


def _lines_starting(ax, prefix: str) -> list:
    return [line for line in ax.get_lines() if (line.get_gid() or "").startswith(prefix)]


def _ax3d(fig=None):
    return (fig or Figure()).add_subplot(projection="3d")


def _png_size(path: Path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == PNG_SIGNATURE and header[12:16] == b"IHDR"
    return struct.unpack(">II", header[16:24])


def test_synthetic_result_is_well_formed(result):
    assert set(REQUIRED_KEYS) <= set(result.channels)
    np.testing.assert_allclose(np.linalg.norm(result.q[:, 3:7], axis=1), 1.0, atol=1e-12)
    assert len(result) == 1401 and result.q.shape == (1401, 9) and result.v.shape == (1401, 8)


# -- save_all -------------------------------------------------------------------------------------------
def test_save_all_writes_every_figure_as_png(tmp_path, result, robot):
    paths = plots.save_all(result, tmp_path / "figs", robot=robot, dpi=60)
    expected = [tmp_path / "figs" / name for name in plots.FIGURE_FILES]
    assert paths == expected
    assert [p.name for p in paths] == [
        "fig_4_1_position_velocity.png", "fig_4_2_force_disturbance.png", "fig_4_3_arm_joints.png",
        "fig_4_4_torque_disturbance.png", "fig_4_5_angular_velocity.png", "fig_4_10_trajectory_3d.png",
        "fig_4_11_snapshots.png", "fig_actuators.png",
    ]
    for path in paths:
        assert path.is_file(), path
        width, height = _png_size(path)
        assert width >= 300 and height >= 300, (path.name, width, height)
        assert path.stat().st_size > 10_000, (path.name, path.stat().st_size)


def test_3d_figures_without_a_robot_draw_body_frames(result):
    ax = plots.fig_trajectory_3d(result, n_vehicles=3).axes[0]
    assert len(_lines_starting(ax, "vehicle_frame:")) == 3 * 3 and not _lines_starting(ax, "rotor:")
    ax = plots.fig_snapshots(result, n_snapshots=5).axes[0]
    assert len(_lines_starting(ax, "snapshot_frame:")) == 3 * 5 and not _lines_starting(ax, "rotor:")


# -- time-series figures really plot the channels --------------------------------------------------------
def test_force_figure_plots_estimate_and_truth_per_axis(result):
    fig = plots.fig_force_disturbance(result)
    axes = [ax for ax in fig.axes if ax.get_lines()]
    assert len(axes) == 3
    for i, ax in enumerate(axes):
        truth, estimate = _line(ax, f"F_true_W[{i}]"), _line(ax, f"F_hat_W[{i}]")
        np.testing.assert_allclose(truth.get_xdata(), result.t, rtol=0, atol=1e-12)
        np.testing.assert_allclose(truth.get_ydata(), result.F_true_W[:, i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(estimate.get_ydata(), result.F_hat_W[:, i], rtol=0, atol=1e-12)
        assert truth.get_linestyle() == "-" and estimate.get_linestyle() == "--"
        assert "m/s^2" in ax.get_ylabel() and "world" in ax.get_ylabel()
        assert ax.get_xlabel() in ("", "t (s)")
        # the payload pick-up at t = 10 s is marked in every panel, labelled in the first
        events = [line for line in ax.get_lines() if line.get_gid() == "payload_event"]
        assert len(events) == 1 and np.allclose(events[0].get_xdata(), 10.0)
        if i == 0:
            assert "pick-up" in events[0].get_label() and "0.1 kg" in events[0].get_label()
            assert "payload pick-up +0.1 kg (t = 10 s)" in [text.get_text() for text in ax.get_legend().get_texts()]
        labels = ax.get_legend().get_texts()
        assert any("truth" in text.get_text() for text in labels)
    assert axes[-1].get_xlabel() == "t (s)"
    assert "4.2" in fig._suptitle.get_text()


def test_position_velocity_figure_rotates_velocity_into_the_world(result):
    dp_W = synthetic_channels()["_dp_W"]
    fig = plots.fig_position_velocity(result)
    for i in range(3):
        np.testing.assert_allclose(_line(fig, f"p_WB[{i}]").get_ydata(), result.q[:, i], atol=1e-12)
        np.testing.assert_allclose(_line(fig, f"p_ref_W[{i}]").get_ydata(), result.p_ref_W[:, i], atol=1e-12)
        assert _line(fig, f"p_ref_W[{i}]").get_linestyle() == ":"
        # v_B was built as R_WB^T dp_W: the plotted world velocity is dp_W again
        np.testing.assert_allclose(_line(fig, f"v_W[{i}]").get_ydata(), dp_W[:, i], atol=1e-9)
        np.testing.assert_allclose(_line(fig, f"v_hat_W[{i}]").get_ydata(), result.v_hat_W[:, i], atol=1e-12)
    assert "(m)" in _line(fig, "p_WB[2]").axes.get_ylabel()
    assert "m/s" in _line(fig, "v_W[2]").axes.get_ylabel()
    assert np.allclose(plots.world_velocity(result), dp_W, atol=1e-9)
    title = fig._suptitle.get_text()
    assert "4.1" in title and "4.6" in title and "synthetic-4.1" in title and "[" not in title


def test_torque_figure_and_angular_velocity_figure(result):
    fig = plots.fig_torque_disturbance(result)
    for i in range(3):
        torque_line = _line(fig, f"T_hat_B[{i}]")
        np.testing.assert_allclose(torque_line.get_ydata(), result.T_hat_B[:, i], atol=1e-12)
        np.testing.assert_allclose(_line(fig, f"T_true_B[{i}]").get_ydata(), result.T_true_B[:, i], atol=1e-12)
        np.testing.assert_allclose(_line(fig, f"w_hat_B[{i}]").get_ydata(), result.w_hat_B[:, i], atol=1e-12)
        np.testing.assert_allclose(_line(fig, f"w_B[{i}]").get_ydata(), result.v[:, 3 + i], atol=1e-12)
        assert "rad/s^2" in torque_line.axes.get_ylabel()
        assert "rad/s" in _line(fig, f"w_B[{i}]").axes.get_ylabel()
    fig = plots.fig_angular_velocity(result)
    for i in range(3):
        np.testing.assert_allclose(_line(fig, f"w_ref_B[{i}]").get_ydata(), result.w_ref_B[:, i], atol=1e-12)
        np.testing.assert_allclose(_line(fig, f"w_B[{i}]").get_ydata(), result.v[:, 3 + i], atol=1e-12)
    assert "4.5" in fig._suptitle.get_text()


def test_arm_figure_in_degrees_and_newton_metres(result):
    fig = plots.fig_arm_joints(result)
    for j in range(2):
        line = _line(fig, f"q_arm[{j}]")
        np.testing.assert_allclose(line.get_ydata(), np.degrees(result.q[:, 7 + j]), atol=1e-12)
        np.testing.assert_allclose(_line(fig, f"q_arm_ref[{j}]").get_ydata(), np.degrees(result.q_arm_ref[:, j]),
                                   atol=1e-12)
        assert "deg" in line.axes.get_ylabel()
        torque = _line(fig, f"tau_arm[{j}]")
        np.testing.assert_allclose(torque.get_ydata(), result.tau_arm[:, j], atol=1e-12)
        assert "N m" in torque.axes.get_ylabel()
    assert max(_line(fig, "q_arm_ref[0]").get_ydata()) == pytest.approx(40.0)


def test_actuator_figure_shades_saturation(result, robot):
    fig = plots.fig_actuators(result, robot=robot)
    for i in range(4):
        line = _line(fig, f"rotor_thrusts[{i}]")
        np.testing.assert_allclose(line.get_ydata(), result.rotor_thrusts[:, i], atol=1e-12)
        assert line.get_label() == robot.rotors[i].name
    np.testing.assert_allclose(_line(fig, "thrust").get_ydata(), result.thrust, atol=1e-12)
    rotor_axes = _line(fig, "rotor_thrusts[0]").axes
    spans = [patch for patch in rotor_axes.patches if patch.get_gid() == "saturation"]
    assert len(spans) == 2  # the two runs of rotor_saturated: [0, 0.3) s and [10, 10.05) s
    starts = sorted(span.get_x() for span in spans)
    np.testing.assert_allclose(starts, [-0.005, 9.995], atol=1e-9)
    assert "(N)" in rotor_axes.get_ylabel()


def test_payload_changes(result):
    assert plots.payload_changes(result) == [(pytest.approx(10.0), pytest.approx(0.1))]
    no_payload = make_result()
    no_payload.channels.pop("payload_mass")
    assert plots.payload_changes(no_payload) == []


# -- draw_vehicle ------------------------------------------------------------------------------------------
def _pose(robot, q_arm=None):
    R_WB = pin.exp3(np.array([0.3, -0.5, 1.1]))
    p_WB = np.array([1.0, -2.0, 3.0])
    return robot.configuration(p_WB=p_WB, R_WB=R_WB, q_arm=q_arm), p_WB, R_WB


@pytest.mark.parametrize("scale", [1.0, 2.5])
def test_draw_vehicle_places_rotors_and_arm_tip(robot, scale):
    q, p_WB, R_WB = _pose(robot, q_arm=[0.7, -0.4])
    ax = _ax3d()
    drawn = plots.draw_vehicle(ax, robot, q, scale=scale)
    assert len(drawn.rotor_rims) == 4
    for rotor in robot.rotors:
        rim = np.array(_line(ax, f"rotor:{rotor.name}").get_data_3d()).T  # closed: first point repeated
        np.testing.assert_allclose(rim[0], rim[-1], atol=1e-12)
        centre = rim[:-1].mean(axis=0)
        np.testing.assert_allclose(centre, p_WB + scale * R_WB @ rotor.p_B, rtol=0, atol=1e-9)
        radii = np.linalg.norm(rim - centre, axis=1)
        np.testing.assert_allclose(radii, scale * plots.ROTOR_RADIUS, atol=1e-9)
        # the disc lies in the plane normal to the rotor axis
        np.testing.assert_allclose((rim - centre) @ (R_WB @ rotor.axis_B), 0.0, atol=1e-9)
    spins = {rotor.spin: _line(ax, f"rotor:{rotor.name}").get_color() for rotor in robot.rotors}
    assert spins[1] != spins[-1]
    ee_W = robot.ee_placement(q).translation
    expected_tip = p_WB + scale * (ee_W - p_WB)
    np.testing.assert_allclose(np.ravel(_line(ax, "ee").get_data_3d()), expected_tip, atol=1e-9)
    tip_segment = np.array(_line(ax, "arm_link:ee").get_data_3d())
    np.testing.assert_allclose(tip_segment[:, -1], expected_tip, atol=1e-9)
    # the arm starts at the body origin and runs through both joints
    first = np.array(_line(ax, f"arm_link:{robot.arm_joint_names[0]}").get_data_3d())
    np.testing.assert_allclose(first[:, 0], p_WB, atol=1e-12)
    assert len(drawn.arm_links) == 3
    # body axes: unit vectors of B, scaled
    for i, name in enumerate("xyz"):
        axis = np.array(_line(ax, f"body_axis:{name}").get_data_3d())
        np.testing.assert_allclose(axis[:, 0], p_WB, atol=1e-12)
        np.testing.assert_allclose(axis[:, 1] - axis[:, 0], 0.3 * scale * R_WB[:, i], atol=1e-12)


def test_draw_vehicle_without_rotors_or_without_arm(borinot, iris):
    q, p_WB, _ = _pose(borinot, q_arm=[0.3, 0.2])
    ax = _ax3d()
    drawn = plots.draw_vehicle(ax, borinot, q)
    assert drawn.rotor_rims == [] and not _lines_starting(ax, "rotor:")
    np.testing.assert_allclose(np.ravel(_line(ax, "ee").get_data_3d()), borinot.ee_placement(q).translation,
                               atol=1e-9)
    assert len(_lines_starting(ax, "arm_link:")) == len(borinot.arm_joint_ids) + 1
    q, p_WB, _ = _pose(iris)
    ax = _ax3d()
    drawn = plots.draw_vehicle(ax, iris, q, label_axes=True)
    assert drawn.ee is None and drawn.arm_links == [] and drawn.rotor_rims == []
    assert len(_lines_starting(ax, "body_axis:")) == 3
    assert {text.get_text() for text in ax.texts} == {"$x_B$", "$y_B$", "$z_B$"}


def test_draw_vehicle_needs_a_3d_axes(robot):
    with pytest.raises(TypeError, match="3D axes"):
        plots.draw_vehicle(Figure().add_subplot(), robot, robot.neutral())


# -- 3D figures ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n_snapshots", [1, 7])
def test_snapshot_figure_draws_frames_at_evenly_spaced_times(result, n_snapshots):
    fig = plots.fig_snapshots(result, n_snapshots=n_snapshots)
    ax = fig.axes[0]
    wanted = np.linspace(result.t[0], result.t[-1], n_snapshots)
    indices = [int(np.argmin(np.abs(result.t - w))) for w in wanted]
    for i, name in enumerate("xyz"):
        glyphs = [line for line in _lines_starting(ax, "snapshot_frame:") if line.get_gid().endswith(":" + name)]
        assert len(glyphs) == n_snapshots
        for number, (line, k) in enumerate(zip(glyphs, indices)):
            assert line.get_gid() == f"snapshot_frame:{number}:{name}"
            points = np.array(line.get_data_3d())
            np.testing.assert_allclose(points[:, 0], result.q[k, :3], atol=1e-12)
            direction = (points[:, 1] - points[:, 0]) / np.linalg.norm(points[:, 1] - points[:, 0])
            R_WB = frames.rotation_from_quat_xyzw(result.q[k, 3:7])
            np.testing.assert_allclose(direction, R_WB[:, i], atol=1e-12)
            assert line.get_color() == plots.AXIS_COLOURS[i]
    spans = np.array([np.ptp(limits) for limits in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())])
    aspect = ax.get_box_aspect()  # equal scales: box sides proportional to the axis spans
    np.testing.assert_allclose(aspect / spans, aspect[0] / spans[0], rtol=1e-9)


def test_snapshot_figure_with_the_vehicle(result, robot):
    fig = plots.fig_snapshots(result, n_snapshots=4, robot=robot)
    ax = fig.axes[0]
    assert len(_lines_starting(ax, "rotor:")) == 4 * 4
    assert len(_lines_starting(ax, "snapshot_frame:")) == 3 * 4


def test_trajectory_figure(result, robot):
    fig = plots.fig_trajectory_3d(result, robot=robot, n_vehicles=3)
    ax = fig.axes[0]
    path = np.array(_line(ax, "p_WB").get_data_3d()).T
    np.testing.assert_allclose(path, result.q[:, :3], atol=1e-12)
    reference = _line(ax, "p_ref_W")
    np.testing.assert_allclose(np.array(reference.get_data_3d()).T, result.p_ref_W, atol=1e-12)
    assert reference.get_linestyle() == "--"
    assert len(_lines_starting(ax, "ee")) == 3 and len(_lines_starting(ax, "rotor:")) == 12
    assert [ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()] == ["x (m)", "y (m)", "z (m)"]


# -- short, diverged and degenerate results ---------------------------------------------------------------
def _render(fig: Figure) -> None:
    """Draw the figure (where bad limits or NaNs would raise); layout skipped for speed."""
    fig.set_layout_engine("none")
    FigureCanvasAgg(fig).draw()


def test_diverged_single_sample_result_plots_with_its_message(robot):
    message = "diverged at t = 0.00 s: |v| > 100 m/s"
    short = make_result(n=1, status="diverged", message=message)
    assert len(short) == 1
    for name in plots.FIGURE_FILES:
        fig = plots.make_figure(name, short, robot=robot)
        title = fig._suptitle.get_text()
        assert message in title and "DIVERGED" in title, (name, title)
        _render(fig)


def test_truncated_diverged_result_plots_what_there_is(robot):
    truncated = make_result(n=300, status="diverged", message="runaway state")
    truncated.channels["F_hat_W"][-1] = np.nan  # the sample where it blew up
    truncated.channels["q"][-1, :3] = np.nan
    drawn = ("fig_4_1_position_velocity.png", "fig_4_2_force_disturbance.png", "fig_4_10_trajectory_3d.png",
             "fig_4_11_snapshots.png")  # the ones the NaNs reach
    for name in plots.FIGURE_FILES:
        fig = plots.make_figure(name, truncated, robot=robot)
        assert "DIVERGED: runaway state" in fig._suptitle.get_text()
        if name in drawn:
            _render(fig)
    line = _line(plots.fig_force_disturbance(truncated), "F_hat_W[0]")
    assert len(line.get_xdata()) == 300 and line.get_xdata()[-1] == pytest.approx(2.99)


def test_empty_and_all_zero_results_plot(robot):
    empty = make_result(n=0, status="interrupted", message="Ctrl-C")
    zeros = make_result()
    for key, value in zeros.channels.items():
        if key not in ("t", "q"):
            zeros.channels[key] = np.zeros_like(value)
    zeros.channels["q"] = np.tile(np.r_[np.zeros(3), 0, 0, 0, 1, 0, 0], (len(zeros), 1))
    for case in (empty, zeros):
        figures = {name: plots.make_figure(name, case, robot=robot) for name in plots.FIGURE_FILES}
        for name in ("fig_4_2_force_disturbance.png", "fig_4_10_trajectory_3d.png", "fig_4_11_snapshots.png"):
            _render(figures[name])
    assert "INTERRUPTED: Ctrl-C" in plots.fig_arm_joints(empty)._suptitle.get_text()


# -- the picture for the README ------------------------------------------------------------------------------
def test_draw_vehicle_example_writes_the_picture(tmp_path):
    spec = importlib.util.spec_from_file_location("draw_vehicle_example", ROOT / "examples" / "draw_vehicle.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    output = tmp_path / "vehicle.png"
    assert example.main(["--output", str(output)]) == 0
    width, height = _png_size(output)
    assert (width, height) == (800, 600)
    assert 10_000 < output.stat().st_size < 200_000


# -- matplotlib stays out of the core ---------------------------------------------------------------------------
def test_only_plots_imports_matplotlib():
    importers = []
    for source in sorted((ROOT / "aerialmanip").rglob("*.py")):
        tree = ast.parse(source.read_text(), filename=str(source))
        for node in ast.walk(tree):
            names = [alias.name for alias in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            if any(name.split(".")[0] in ("matplotlib", "mpl_toolkits") for name in names):
                importers.append(source.relative_to(ROOT).as_posix())
    assert sorted(set(importers)) == ["aerialmanip/plots.py"]


def test_plots_import_uses_no_pyplot():
    code = (
        "import sys, aerialmanip\n"
        "assert 'matplotlib' not in sys.modules\n"
        "import aerialmanip.plots\n"
        "print('matplotlib' in sys.modules, 'matplotlib.pyplot' in sys.modules)"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.split() == ["True", "False"]


def test_round_off_panels_are_drawn_flat_not_as_noise():
    """A channel that is only round-off (1e-15) gets the minimum span instead of autoscaled noise."""
    result = make_result()
    noise = 1e-15 * np.sin(np.arange(len(result)))
    result.channels["T_true_B"][:, 0] = noise
    result.channels["T_hat_B"][:, 0] = -noise
    figure = plots.fig_torque_disturbance(result)
    panel = next(ax for ax in figure.axes if any(line.get_gid() == "T_true_B[0]" for line in ax.lines))
    low, high = panel.get_ylim()
    assert high - low >= plots.MINIMUM_SPAN
    real = next(ax for ax in figure.axes if any(line.get_gid() == "T_true_B[1]" for line in ax.lines))
    assert real.get_ylim()[1] - real.get_ylim()[0] > 10 * plots.MINIMUM_SPAN  # real signals keep their autoscale
