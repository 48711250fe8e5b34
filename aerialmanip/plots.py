"""The thesis's figures (chapter 4) from a :class:`~aerialmanip.sim.result.SimResult`.

The only module of the package that imports matplotlib.  Figures are built as
:class:`matplotlib.figure.Figure` objects (no pyplot, no global state, no display
needed) and written as PNG by :func:`save_all`.

=============  ===============================  =================================
thesis figure  function                         file written by :func:`save_all`
=============  ===============================  =================================
4.1 / 4.6      :func:`fig_position_velocity`    ``fig_4_1_position_velocity.png``
4.2 / 4.7      :func:`fig_force_disturbance`    ``fig_4_2_force_disturbance.png``
4.3            :func:`fig_arm_joints`           ``fig_4_3_arm_joints.png``
4.4 / 4.8      :func:`fig_torque_disturbance`   ``fig_4_4_torque_disturbance.png``
4.5 / 4.9      :func:`fig_angular_velocity`     ``fig_4_5_angular_velocity.png``
4.10           :func:`fig_trajectory_3d`        ``fig_4_10_trajectory_3d.png``
4.11           :func:`fig_snapshots`            ``fig_4_11_snapshots.png``
(not thesis)   :func:`fig_actuators`            ``fig_actuators.png``
=============  ===============================  =================================

The vehicle: :func:`draw_vehicle` (body axes, rotor discs, arm, end effector) on
any 3D axes; ``examples/draw_vehicle.py`` writes ``docs/images/vehicle.png``.

Styles: truth solid, estimate dashed, reference dotted; x red, y green, z blue (as
the body axes).  Each plotted series carries a ``gid`` naming its channel and
component, e.g. ``"F_hat_W[2]"``, so tests and scripts can find it.
"""

from __future__ import annotations

import os
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.colors as mcolors
import numpy as np
import pinocchio as pin
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from . import frames
from .sim.result import ExitStatus, SimResult

ROTOR_RADIUS = 0.127
"""Rotor disc radius drawn, m (the shipped URDF's rotor cylinders; 10 inch props)."""

AXIS_NAMES = ("x", "y", "z")
AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")
"""Colours of the x, y, z components (and of the body axes)."""
SERIES_COLOURS = ("#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f", "#1f77b4")
"""Colours of joints and rotors, by index."""
SPIN_COLOURS = {1: "#3d8bd9", -1: "#f28c28"}
"""Rotor disc colours: ccw blue, cw orange (the shipped URDF's materials)."""
STYLES = {
    "truth": dict(linestyle="-", linewidth=1.8, alpha=0.85),
    "estimate": dict(linestyle="--", linewidth=1.4),
    "reference": dict(linestyle=":", linewidth=2.0),
}
TIME_LABEL = "t (s)"

FIGURE_FILES = {
    "fig_4_1_position_velocity.png": "fig_position_velocity",
    "fig_4_2_force_disturbance.png": "fig_force_disturbance",
    "fig_4_3_arm_joints.png": "fig_arm_joints",
    "fig_4_4_torque_disturbance.png": "fig_torque_disturbance",
    "fig_4_5_angular_velocity.png": "fig_angular_velocity",
    "fig_4_10_trajectory_3d.png": "fig_trajectory_3d",
    "fig_4_11_snapshots.png": "fig_snapshots",
    "fig_actuators.png": "fig_actuators",
}
"""File name written by :func:`save_all` -> name of the function drawing it."""


# -- shared helpers ------------------------------------------------------------------------------
def _darker(colour: str, factor: float = 0.6) -> tuple:
    return tuple(factor * c for c in mcolors.to_rgb(colour))


def status_line(result: SimResult) -> str:
    """'' for a completed run without a message, else e.g. 'DIVERGED: <message>'."""
    try:
        status = result.status
    except ValueError:
        status = None
    text = str(result.meta.get("status", "")) if status is None else status.value
    message = result.message
    if status is ExitStatus.COMPLETED:
        return message or ""
    return f"{text.upper()}: {message}" if message else text.upper()


def _title(fig: Figure, result: SimResult, what: str, thesis: str | None) -> None:
    """Suptitle: what the figure shows; the thesis figure and scenario; the exit status if not completed."""
    scenario = result.meta.get("scenario") or "?"
    source = f"thesis Fig {thesis}" if thesis else "not in the thesis"
    lines = [what, f"{source}; scenario '{scenario}'"]
    status = status_line(result)
    if status:
        lines += textwrap.wrap(status, width=90)
    fig.suptitle("\n".join(lines), fontsize=11)


def _figure(rows: int, cols: int = 1, size=(10.0, 7.5)):
    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    for ax in axes[-1]:
        ax.set_xlabel(TIME_LABEL)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    return fig, axes


def _plot(ax, t, y, kind: str, colour, label: str, gid: str):
    """One time series in the style of its kind (truth, estimate, reference)."""
    style = dict(STYLES[kind])
    if kind in ("estimate", "reference"):  # darker, drawn over the truth
        colour = _darker(colour)
    if len(t) < 2:
        style["marker"] = "o"
    (line,) = ax.plot(t, y, color=colour, label=label, **style)
    line.set_gid(gid)
    return line


def _component_panels(axes, t, curves, ylabel: str) -> None:
    """Per-axis panels (x, y, z) of several curves, one panel per component.

    curves : list of (kind, key, array (N, 3), label); ylabel : format with ``{axis}``.
    """
    for i, ax in enumerate(axes):
        for kind, key, values, label in curves:
            _plot(ax, t, values[:, i], kind, AXIS_COLOURS[i], label, f"{key}[{i}]")
        ax.set_ylabel(ylabel.format(axis=AXIS_NAMES[i]))
        _minimum_span(ax)


MINIMUM_SPAN = 1e-6
"""Smallest y range drawn (in the panel's unit): round-off (1e-15) shows as a flat line, not as noise."""


def _minimum_span(ax, span: float = MINIMUM_SPAN) -> None:
    low, high = ax.get_ylim()
    if high - low < span:
        middle = 0.5 * (low + high)
        ax.set_ylim(middle - span / 2, middle + span / 2)


def _legends(axes) -> None:
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="best", framealpha=0.85)


def payload_changes(result: SimResult) -> list[tuple[float, float]]:
    """(time s, mass change kg) for each sample where ``payload_mass`` changes."""
    mass = result.channels.get("payload_mass")
    if mass is None or len(mass) < 2:
        return []
    steps = np.flatnonzero(np.abs(np.diff(mass)) > 1e-12) + 1
    return [(float(result.t[k]), float(mass[k] - mass[k - 1])) for k in steps]


def _mark_payload(axes, result: SimResult) -> None:
    """A vertical line at each payload pick-up (or drop), in the legend of the first axes."""
    for n, ax in enumerate(axes):
        for time, change in payload_changes(result):
            verb = "pick-up" if change > 0 else "drop"
            label = f"payload {verb} {change:+.3g} kg (t = {time:g} s)" if n == 0 else None
            ax.axvline(time, color="0.35", linestyle="-.", linewidth=1.0, label=label, gid="payload_event")


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where a boolean mask is True."""
    mask = np.asarray(mask, dtype=bool).ravel()
    if not mask.size:
        return []
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _shade(ax, t, mask, colour: str, label: str) -> None:
    """Shade the time spans where mask is True (one sample wide at least)."""
    if mask is None or not len(t):
        return
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.01
    for n, (start, end) in enumerate(_runs(mask)):
        ax.axvspan(t[start] - dt / 2, t[end - 1] + dt / 2, color=colour, alpha=0.25, linewidth=0,
                   label=label if n == 0 else None, gid="saturation")


def _columns(values) -> np.ndarray:
    """A channel as a 2D (N, k) array (a (N,) channel becomes (N, 1))."""
    values = np.asarray(values)
    return values[:, None] if values.ndim == 1 else values


def _no_data(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")


def world_velocity(result: SimResult) -> np.ndarray:
    """v_W = R_WB v_B per sample, m/s, shape (N, 3)."""
    q, v = np.asarray(result.q), np.asarray(result.v)
    return np.array([frames.rotation_from_quat_xyzw(qk[frames.QUAT_WB]) @ vk[frames.V_B]
                     for qk, vk in zip(q, v)]).reshape(-1, 3)


# -- time-series figures ---------------------------------------------------------------------------
def fig_position_velocity(result: SimResult) -> Figure:
    """Thesis Figs 4.1 / 4.6: a) p_WB vs p_ref_W, b) v_W vs the force observer's v_hat_W."""
    fig, axes = _figure(3, 2, size=(12.0, 7.5))
    t = result.t
    _component_panels(axes[:, 0], t, [("truth", "p_WB", result.q[:, frames.P_WB], "position"),
                                      ("reference", "p_ref_W", result.p_ref_W, "reference")], "{axis} (m)")
    _component_panels(axes[:, 1], t, [("truth", "v_W", world_velocity(result), "velocity"),
                                      ("estimate", "v_hat_W", result.v_hat_W, "observer estimate")],
                      "$v_{{{axis}}}$ (m/s, world)")
    axes[0, 0].set_title("a) position vs reference")
    axes[0, 1].set_title("b) velocity vs observer estimate")
    _mark_payload(axes.flat, result)
    _legends(axes.flat)
    _title(fig, result, "Position and linear velocity", "4.1 / 4.6")
    return fig


def fig_force_disturbance(result: SimResult) -> Figure:
    """Thesis Figs 4.2 / 4.7: force disturbance F_a, estimate F_hat_W vs truth F_true_W."""
    fig, axes = _figure(3, 1)
    _component_panels(axes[:, 0], result.t, [("truth", "F_true_W", result.F_true_W, "truth $F_a$"),
                                             ("estimate", "F_hat_W", result.F_hat_W, r"estimate $\hat F_a$")],
                      r"$F_{{a,{axis}}}$ ($\mathrm{{m/s^2}}$, world)")
    _mark_payload(axes[:, 0], result)
    _legends(axes[:, 0])
    _title(fig, result, "Force disturbance $F_a$: observer estimate vs truth", "4.2 / 4.7")
    return fig


def fig_arm_joints(result: SimResult) -> Figure:
    """Thesis Fig 4.3: arm joint angles vs references (deg), and joint torques (N m)."""
    q_arm, q_ref = _columns(result.q)[:, 7:], _columns(result.q_arm_ref)
    n = q_arm.shape[1]
    fig, axes = _figure(max(n, 1) + 1, 1, size=(10.0, 2.4 * (max(n, 1) + 1) + 0.8))
    t, tau = result.t, _columns(result.tau_arm)
    for j in range(n):
        ax, colour = axes[j, 0], SERIES_COLOURS[j % len(SERIES_COLOURS)]
        _plot(ax, t, np.degrees(q_arm[:, j]), "truth", colour, f"$q_{j + 1}$", f"q_arm[{j}]")
        if j < q_ref.shape[1]:
            _plot(ax, t, np.degrees(q_ref[:, j]), "reference", colour, f"$q_{{{j + 1},d}}$ reference",
                  f"q_arm_ref[{j}]")
        ax.set_ylabel(f"$q_{j + 1}$ (deg)")
    if n == 0:
        _no_data(axes[0, 0], "this robot has no arm joints")
        axes[0, 0].set_ylabel("q (deg)")
    ax = axes[-1, 0]
    for j in range(tau.shape[1]):
        _plot(ax, t, tau[:, j], "truth", SERIES_COLOURS[j % len(SERIES_COLOURS)], f"$\\tau_{j + 1}$", f"tau_arm[{j}]")
    _shade(ax, t, result.channels.get("arm_saturated"), "#d62728", "effort limit hit")
    ax.set_ylabel("joint torque (N m)")
    _mark_payload(axes[:, 0], result)
    _legends(axes[:, 0])
    _title(fig, result, "Arm joints: angle vs reference, and joint torques", "4.3")
    return fig


def fig_torque_disturbance(result: SimResult) -> Figure:
    """Thesis Figs 4.4 / 4.8: a) T_hat_B vs T_true_B, b) w_B vs the torque observer's w_hat_B."""
    fig, axes = _figure(3, 2, size=(12.0, 7.5))
    t = result.t
    _component_panels(axes[:, 0], t, [("truth", "T_true_B", result.T_true_B, "truth $T$"),
                                      ("estimate", "T_hat_B", result.T_hat_B, r"estimate $\hat T$")],
                      r"$T_{{{axis}}}$ ($\mathrm{{rad/s^2}}$, body)")
    _component_panels(axes[:, 1], t, [("truth", "w_B", result.v[:, frames.W_B], r"$\Omega$"),
                                      ("estimate", "w_hat_B", result.w_hat_B, r"estimate $\hat\Omega$")],
                      r"$\Omega_{{{axis}}}$ (rad/s, body)")
    axes[0, 0].set_title("a) torque disturbance estimate vs truth")
    axes[0, 1].set_title(r"b) angular velocity $\Omega$ vs observer estimate")
    _mark_payload(axes.flat, result)
    _legends(axes.flat)
    _title(fig, result, r"Torque disturbance $T$ and $\Omega$ estimation", "4.4 / 4.8")
    return fig


def fig_angular_velocity(result: SimResult) -> Figure:
    """Thesis Figs 4.5 / 4.9: angular velocity w_B vs its reference w_ref_B."""
    fig, axes = _figure(3, 1)
    _component_panels(axes[:, 0], result.t, [("truth", "w_B", result.v[:, frames.W_B], r"$\Omega$"),
                                             ("reference", "w_ref_B", result.w_ref_B, r"reference $\Omega_d$")],
                      r"$\Omega_{{{axis}}}$ (rad/s, body)")
    _mark_payload(axes[:, 0], result)
    _legends(axes[:, 0])
    _title(fig, result, r"Angular velocity $\Omega$ vs reference $\Omega_d$", "4.5 / 4.9")
    return fig


def fig_actuators(result: SimResult, robot=None) -> Figure:
    """Each rotor's thrust (N) with the allocation's saturation shaded, and the total thrust."""
    fig, axes = _figure(2, 1, size=(10.0, 6.5))
    t, thrusts = result.t, _columns(result.rotor_thrusts)
    rotors = getattr(robot, "rotors", ()) if robot is not None else ()
    ax = axes[0, 0]
    for i in range(thrusts.shape[1]):
        name = rotors[i].name if i < len(rotors) else f"rotor {i}"
        _plot(ax, t, thrusts[:, i], "truth", SERIES_COLOURS[i % len(SERIES_COLOURS)], name, f"rotor_thrusts[{i}]")
    if rotors:
        ax.axhline(max(r.max_thrust for r in rotors), color="0.3", linestyle=":", label="$f_{max}$")
    if thrusts.shape[1] == 0:
        _no_data(ax, "no rotor thrusts logged")
    _shade(ax, t, result.channels.get("rotor_saturated"), "#d62728", "allocation saturated")
    ax.set_ylabel("rotor thrust (N)")
    ax = axes[1, 0]
    _plot(ax, t, result.thrust, "truth", "#1f77b4", "total thrust $f$", "thrust")
    if robot is not None:
        ax.axhline(robot.total_mass * frames.GRAVITY, color="0.3", linestyle=":",
                   label=f"hover thrust $m g$ ({robot.total_mass:.2f} kg, no payload)")
    _shade(ax, t, result.channels.get("rotor_saturated"), "#d62728", "allocation saturated")
    ax.set_ylabel("total thrust (N)")
    _mark_payload(axes[:, 0], result)
    _legends(axes[:, 0])
    _title(fig, result, "Actuators: rotor thrusts and total thrust", None)
    return fig


# -- drawing the vehicle -----------------------------------------------------------------------------
@dataclass
class VehicleArtists:
    """What :func:`draw_vehicle` drew, with the world positions it drew them at."""

    body_axes: list = field(default_factory=list)
    rotor_rims: list = field(default_factory=list)
    rotor_centres_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    arm_links: list = field(default_factory=list)
    ee: object = None
    ee_W: np.ndarray | None = None


def draw_frame(ax, p_W, R_WB, length: float = 0.3, *, gid: str = "body_axis", labels=None,
               linewidth: float = 2.0, arrows: bool = True) -> list:
    """Draw a frame's unit vectors (x red, y green, z blue) from ``p_W`` along R_WB's columns.

    Each axis is a Line3D (gid ``f"{gid}:{x|y|z}"``) from the origin to its tip, with
    an arrowhead; ``labels`` (three strings) are written beside the tips.
    """
    p_W, R_WB = np.asarray(p_W, dtype=float), np.asarray(R_WB, dtype=float)
    lines = []
    for i in range(3):
        tip = p_W + length * R_WB[:, i]
        (line,) = ax.plot(*np.column_stack((p_W, tip)), color=AXIS_COLOURS[i], linewidth=linewidth,
                          solid_capstyle="round", zorder=6)
        line.set_gid(f"{gid}:{AXIS_NAMES[i]}")
        lines.append(line)
        if arrows:
            head = 0.3 * length * R_WB[:, i]
            ax.quiver(*(tip - head), *head, color=AXIS_COLOURS[i], arrow_length_ratio=0.9,
                      linewidth=linewidth, zorder=6)
        if labels is not None:
            label_at = p_W + 1.18 * length * R_WB[:, i]
            ax.text(*label_at, labels[i], color=AXIS_COLOURS[i], fontsize=11, fontweight="bold",
                    ha="center", va="center", zorder=7)
    return lines


def _circle_B(centre_B, axis_B, radius, n=48) -> np.ndarray:
    """n + 1 points (closed) of a circle in the plane normal to axis_B, shape (n + 1, 3)."""
    axis = np.asarray(axis_B, dtype=float) / np.linalg.norm(axis_B)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    angle = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return centre_B + radius * (np.outer(np.cos(angle), u) + np.outer(np.sin(angle), w))


def draw_vehicle(ax, robot, q, scale: float = 1.0, *, rotor_radius: float = ROTOR_RADIUS,
                 axis_length: float = 0.3, label_axes: bool = False, body_axes: bool = True,
                 alpha: float = 1.0) -> VehicleArtists:
    """Draw the vehicle on a 3D axes at configuration q (nq,).

    Body axes at the base (x red, y green, z blue), a rotor disc of ``rotor_radius``
    at each ``robot.rotors[i].p_B`` (ccw blue, cw orange) with a beam to the base,
    the arm as segments through the joint origins to the end-effector frame, and the
    end effector as a dot.  ``scale`` enlarges the drawing about the base origin (the
    base stays at p_WB).  Robots without rotors or without an arm draw what they
    have.  Returns the artists and the world points they were drawn at.
    """
    if getattr(ax, "name", "") != "3d":
        raise TypeError("draw_vehicle needs a 3D axes: fig.add_subplot(projection='3d')")
    q = np.asarray(q, dtype=float)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    p_WB, R_WB = q[frames.P_WB].copy(), frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])

    def world(p_W):  # a point placed by the kinematics, scaled about the base origin
        return p_WB + scale * (np.asarray(p_W) - p_WB)

    drawn = VehicleArtists()
    drawn.rotor_centres_W = np.array([p_WB + scale * R_WB @ r.p_B for r in robot.rotors]).reshape(-1, 3)
    for rotor, centre_W in zip(robot.rotors, drawn.rotor_centres_W):
        colour = SPIN_COLOURS.get(rotor.spin, "0.5")
        ax.plot(*np.column_stack((p_WB, centre_W)), color="0.25", linewidth=3.0 * alpha + 0.5, alpha=alpha,
                zorder=2)
        rim = p_WB + scale * _circle_B(rotor.p_B, rotor.axis_B, rotor_radius) @ R_WB.T
        ax.add_collection3d(Poly3DCollection([rim[:-1]], facecolor=colour, edgecolor="none", alpha=0.25 * alpha,
                                             zorder=1))
        (line,) = ax.plot(*rim.T, color=_darker(colour, 0.8), linewidth=1.2, alpha=alpha, zorder=1.5)
        line.set_gid(f"rotor:{rotor.name}")
        drawn.rotor_rims.append(line)
    _draw_body_box(ax, p_WB, R_WB, scale, alpha)
    for joint_id in robot.arm_joint_ids:
        parent = robot.model.parents[joint_id]
        start, end = world(data.oMi[parent].translation), world(data.oMi[joint_id].translation)
        drawn.arm_links.append(_arm_segment(ax, start, end, robot.model.names[joint_id], alpha))
    if robot.ee_frame_id is not None:
        ee_frame = robot.model.frames[robot.ee_frame_id]
        drawn.ee_W = world(data.oMf[robot.ee_frame_id].translation)
        drawn.arm_links.append(_arm_segment(ax, world(data.oMi[ee_frame.parentJoint].translation), drawn.ee_W,
                                            "ee", alpha))
        (drawn.ee,) = ax.plot(*drawn.ee_W[:, None], marker="o", markersize=7, color="#c0392b",
                              markeredgecolor="k", linestyle="none", alpha=alpha, zorder=5)
        drawn.ee.set_gid("ee")
    if body_axes:
        labels = ("$x_B$", "$y_B$", "$z_B$") if label_axes else None
        drawn.body_axes = draw_frame(ax, p_WB, R_WB, axis_length * scale, labels=labels)
    return drawn


def _arm_segment(ax, start, end, name: str, alpha: float):
    (line,) = ax.plot(*np.column_stack((start, end)), color="#e0561b", linewidth=4.0, alpha=alpha,
                      marker="o", markersize=4, markerfacecolor="k", markeredgecolor="k",
                      solid_capstyle="round", zorder=4)
    line.set_gid(f"arm_link:{name}")
    return line


def _draw_body_box(ax, p_WB, R_WB, scale, alpha, size=(0.18, 0.12)) -> None:
    """The body as a flat dark rectangle in its x-y plane."""
    hx, hy = size[0] / 2, size[1] / 2
    corners_B = np.array([[hx, hy, 0], [-hx, hy, 0], [-hx, -hy, 0], [hx, -hy, 0]])
    corners_W = p_WB + scale * corners_B @ R_WB.T
    ax.add_collection3d(Poly3DCollection([corners_W], facecolor="0.3", edgecolor="0.1", alpha=0.85 * alpha,
                                         zorder=3))


# -- 3D figures ---------------------------------------------------------------------------------------
def _axes_3d(fig: Figure):
    ax = fig.add_subplot(projection="3d")
    ax.set_xlabel("x (m)", labelpad=8)
    ax.set_ylabel("y (m)", labelpad=8)
    ax.set_zlabel("z (m)", labelpad=10)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=5))
    return ax


def equal_aspect_3d(ax, points, margin: float = 0.3, cube: bool = False, zoom: float = 1.0) -> None:
    """Limits around the points (M, 3) with equal scales on x, y and z.

    The box is shaped like the data (plus ``margin`` m on every side), or a cube;
    ``zoom`` enlarges it in the axes (mplot3d's box zoom).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    points = points[np.all(np.isfinite(points), axis=1)]
    if not len(points):
        points = np.zeros((1, 3))
    low, high = points.min(axis=0), points.max(axis=0)
    centre, half = (low + high) / 2, (high - low) / 2 + max(margin, 1e-3)
    if cube:
        half = np.full(3, half.max())
    ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
    ax.set_ylim(centre[1] - half[1], centre[1] + half[1])
    ax.set_zlim(centre[2] - half[2], centre[2] + half[2])
    ax.set_box_aspect(tuple(half / half.max()), zoom=zoom)


def snapshot_indices(t, n: int, valid=None) -> np.ndarray:
    """Indices of the samples nearest n evenly spaced times from t[0] to t[-1] (unique).

    valid : optional (N,) mask; only those samples are chosen (e.g. finite states).
    """
    t = np.asarray(t, dtype=float)
    candidates = np.arange(len(t)) if valid is None else np.flatnonzero(valid)
    if not len(candidates) or n < 1:
        return np.zeros(0, dtype=int)
    times = t[candidates]
    wanted = np.linspace(times[0], times[-1], n)
    return np.unique([int(candidates[np.argmin(np.abs(times - w))]) for w in wanted])


def _finite_states(result: SimResult) -> np.ndarray:
    """(N,) mask of the samples whose configuration is finite (a diverged run ends in NaN)."""
    return np.all(np.isfinite(_columns(result.q)), axis=1)


def _path(ax, result: SimResult, finite: np.ndarray):
    p, ref = result.q[:, frames.P_WB], np.asarray(result.p_ref_W)
    style = dict(marker="o") if len(p) < 2 else {}
    (path,) = ax.plot(*p.T, color="#1f77b4", linewidth=1.6, label="path $p_{WB}$", **style)
    path.set_gid("p_WB")
    still = len(ref) > 0 and float(np.nanmax(np.ptp(ref, axis=0))) < 1e-9  # a set point: show it as a marker
    (reference,) = ax.plot(*ref.T, color="0.2", linestyle="--", linewidth=1.2, label="reference $p_{ref}$",
                           **(dict(marker="x", markersize=9, markevery=[0]) if still else style))
    reference.set_gid("p_ref_W")
    if np.any(finite):
        first, last = p[finite][0], p[finite][-1]
        ax.scatter(*first, color="#2ca02c", s=30, label="start", depthshade=False)
        ax.scatter(*last, color="#d62728", s=30, label="end", depthshade=False)
    return np.vstack((p[finite], ref))


def arc_length_indices(p, n: int, valid=None) -> np.ndarray:
    """Indices of n samples evenly spaced along the path p (N, 3) (by time if it does not move)."""
    p = np.asarray(p, dtype=float).reshape(-1, 3)
    candidates = np.arange(len(p)) if valid is None else np.flatnonzero(valid)
    if len(candidates) < 2 or n < 1:
        return candidates[:n]
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(p[candidates], axis=0), axis=1))))
    if s[-1] < 1e-6:
        return candidates[np.unique(np.round(np.linspace(0, len(candidates) - 1, n)).astype(int))]
    return np.unique([int(candidates[np.argmin(np.abs(s - target))]) for target in np.linspace(0.0, s[-1], n)])


def _time_labels(ax, points, times, offset, near: float, **style) -> None:
    """Write the times beside the points, one label for points closer than ``near``."""
    groups: list[list[int]] = []
    for k, point in enumerate(points):
        for group in groups:
            if np.linalg.norm(points[group[0]] - point) < near:
                group.append(k)
                break
        else:
            groups.append([k])
    for group in groups:
        text = ", ".join(f"{times[k]:.1f}" for k in group)
        ax.text(*(points[group[0]] + offset), f"t = {text} s", **style)


def fig_trajectory_3d(result: SimResult, robot=None, n_vehicles: int = 4) -> Figure:
    """Thesis Fig 4.10: the 3D path of p_WB (reference dashed), the vehicle drawn at a few instants.

    The instants are evenly spaced along the path.  Without ``robot`` only the body
    frames are drawn there (gid ``f"vehicle_frame:{k}:{axis}"``).
    """
    fig = Figure(figsize=(8.0, 7.5), layout="constrained")
    ax = _axes_3d(fig)
    finite = _finite_states(result)
    points = [_path(ax, result, finite)]
    instants = arc_length_indices(result.q[:, frames.P_WB], n_vehicles, finite)
    for k in instants:
        q = result.q[k]
        if robot is not None:
            drawn = draw_vehicle(ax, robot, q, axis_length=0.25)
            points.append(drawn.rotor_centres_W)
        else:
            draw_frame(ax, q[:3], frames.rotation_from_quat_xyzw(q[frames.QUAT_WB]), 0.3, gid=f"vehicle_frame:{k}")
    _time_labels(ax, result.q[instants, :3], result.t[instants], np.array([0.0, 0.0, 0.4]), 0.5,
                 fontsize=8, ha="center")
    equal_aspect_3d(ax, np.vstack(points), margin=0.5, cube=True)
    ax.legend(fontsize=8, loc="upper left")
    _title(fig, result, "Trajectory of the aerial manipulator", "4.10")
    return fig


def fig_snapshots(result: SimResult, n_snapshots: int = 10, robot=None, frame_length: float | None = None) -> Figure:
    """Thesis Fig 4.11: the body frame's unit vectors at n_snapshots evenly spaced times.

    Body axes x red, y green, z blue, each a Line3D with gid
    ``f"snapshot_frame:{k}:{axis}"`` (k the snapshot number), the origins dotted in
    a colour for the time (colour bar); with ``robot`` the rotor discs and the arm
    are drawn too (faint).  Equal aspect, for papers.
    """
    fig = Figure(figsize=(8.0, 7.0), layout="constrained")
    ax = _axes_3d(fig)
    p = result.q[:, frames.P_WB]
    (path,) = ax.plot(*p.T, color="0.6", linewidth=1.0, label="path $p_{WB}$")
    path.set_gid("p_WB")
    finite = _finite_states(result)
    indices = snapshot_indices(result.t, n_snapshots, finite)
    extent = float(np.max(np.ptp(p[finite], axis=0))) if np.any(finite) else 0.0
    length = frame_length if frame_length is not None else float(np.clip(extent / 8.0, 0.2, 2.0))
    for number, k in enumerate(indices):
        R_WB = frames.rotation_from_quat_xyzw(result.q[k, frames.QUAT_WB])
        if robot is not None:
            draw_vehicle(ax, robot, result.q[k], body_axes=False, alpha=0.45)
        draw_frame(ax, p[k], R_WB, length, gid=f"snapshot_frame:{number}", arrows=True)
    if len(indices) > 1:
        times = result.t[indices]
        dots = ax.scatter(*p[indices].T, c=times, cmap="viridis", s=28, depthshade=False, edgecolors="k",
                          linewidths=0.5)
        fig.colorbar(dots, ax=ax, shrink=0.6, pad=0.08, label="time of the snapshot (s)")
    elif len(indices):
        ax.text(*p[indices[0]], f"  t = {result.t[indices[0]]:.2f} s", fontsize=8)
    for i, name in enumerate(("$x_B$", "$y_B$", "$z_B$")):
        ax.plot([], [], color=AXIS_COLOURS[i], linewidth=2.0, label=name)
    equal_aspect_3d(ax, p[finite], margin=1.2 * length, cube=True)
    ax.legend(fontsize=8, loc="upper left")
    instants = f"{len(indices)} evenly spaced instants" if len(indices) != 1 else "1 instant"
    _title(fig, result, f"Body frame (unit vectors of B) at {instants}", "4.11")
    return fig


# -- comparisons -----------------------------------------------------------------------------------------
def fig_position_error_comparison(results: dict, title: str = "") -> Figure:
    """Position error |p_WB - p_ref_W| (cm, log scale) over time, one line per labelled result.

    results : {label: SimResult}, e.g. one scenario under several controllers.
    """
    fig, axes = _figure(2, 1, size=(10.0, 6.0))
    position, attitude = axes[0, 0], axes[1, 0]
    for label, result in results.items():
        error_cm = 100.0 * np.linalg.norm(result.q[:, :3] - result.p_ref_W, axis=1)
        (line,) = position.semilogy(result.t, np.maximum(error_cm, 1e-4), label=label)
        line.set_gid(f"position_error:{label}")
        angle = result.channels.get("attitude_error_deg")
        if angle is not None:
            attitude.semilogy(result.t, np.maximum(angle, 1e-5), label=label, color=line.get_color()).pop().set_gid(f"attitude_error:{label}")
    position.set_ylabel("position error (cm)")
    attitude.set_ylabel("attitude error (deg)")
    for ax in (position, attitude):
        ax.legend(fontsize=8, loc="best", framealpha=0.85)
    fig.suptitle(f"{title}: position and attitude error by configuration" if title else "Position and attitude error", fontsize=11)
    return fig


# -- all of them -----------------------------------------------------------------------------------------
def make_figure(name: str, result: SimResult, robot=None, n_snapshots: int = 10) -> Figure:
    """The figure written as ``name`` (a key of :data:`FIGURE_FILES`)."""
    function = FIGURE_FILES[name]
    draw = globals()[function]
    if function in ("fig_trajectory_3d", "fig_actuators"):
        return draw(result, robot=robot)
    if function == "fig_snapshots":
        return draw(result, n_snapshots=n_snapshots, robot=robot)
    return draw(result)


def save_all(result: SimResult, out_dir: str | os.PathLike, robot=None, dpi: int = 110,
             n_snapshots: int = 10) -> list[Path]:
    """Write every figure of :data:`FIGURE_FILES` as PNG in ``out_dir``; returns their paths.

    ``robot`` (optional) draws the vehicle in the 3D figures and the thrust limits.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name in FIGURE_FILES:
        path = out_dir / name
        make_figure(name, result, robot=robot, n_snapshots=n_snapshots).savefig(path, dpi=dpi)
        written.append(path)
    return written


# -- sweeps ------------------------------------------------------------------------------------------------------
def _sweep_grid(metrics: list[str]):
    """A figure with one panel per metric (a list of them, in order; spare panels hidden)."""
    ncols = min(4, len(metrics))
    nrows = -(-len(metrics) // ncols)
    figure = Figure(figsize=(3.2 * ncols, 2.4 * nrows))
    axes = list(figure.subplots(nrows, ncols, squeeze=False).flat)  # a list: the panels are walked twice
    for ax in axes[len(metrics):]:
        ax.axis("off")
    # fixed spacing: tight_layout costs seconds on a figure of 30 panels
    figure.subplots_adjust(hspace=0.7, wspace=0.35, top=1 - 1.0 / (2.4 * nrows), bottom=0.4 / (2.4 * nrows))
    return figure, axes[:len(metrics)]


def _sweep_panel(ax, title: str, xlabel: str | None = None) -> None:
    ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.locator_params(nbins=4)  # few ticks: drawing them is most of a panel's cost
    if xlabel:
        ax.set_xlabel(xlabel, fontsize=7)


def sweep_figures(rows: list[dict], parameters: list[str], metrics: list[str], out_dir, name: str, dpi: int = 90) -> list[Path]:
    """A sweep's figures: ``sweep_vs_<parameter>.png`` (each metric against that parameter,
    diverged vehicles in red) and ``sweep_histograms.png``.  rows : one dict per vehicle
    with its ``status``, the parameters and the metrics (numbers)."""
    out_dir = Path(out_dir)
    written = []
    for parameter in parameters:
        slug = "".join(c if c.isalnum() else "_" for c in parameter).strip("_").replace("__", "_")
        written.append(out_dir / f"sweep_vs_{slug}.png")
        sweep_scatter_figure(rows, parameter, metrics, name).savefig(written[-1], dpi=dpi)
    written.append(out_dir / "sweep_histograms.png")
    sweep_histogram_figure(rows, metrics, name).savefig(written[-1], dpi=dpi)
    return written


def sweep_scatter_figure(rows: list[dict], parameter: str, metrics: list[str], name: str) -> Figure:
    """Each metric of ``rows`` against ``parameter``, a panel each (diverged vehicles in red)."""
    colours = ["tab:red" if row.get("status") == "diverged" else "tab:blue" for row in rows]
    figure, axes = _sweep_grid(metrics)
    for ax, metric in zip(axes, metrics):
        ax.scatter([row[parameter] for row in rows], [row[metric] for row in rows], s=6, c=colours)
        _sweep_panel(ax, metric, parameter)
    figure.suptitle(f"{name}: metrics against {parameter} ({len(rows)} vehicles; red: diverged)", fontsize=10)
    return figure


def sweep_histogram_figure(rows: list[dict], metrics: list[str], name: str) -> Figure:
    """The distribution of each metric of ``rows``, a panel each."""
    figure, axes = _sweep_grid(metrics)
    for ax, metric in zip(axes, metrics):
        ax.hist([row[metric] for row in rows], bins=min(30, max(5, len(rows) // 4)), color="tab:blue")
        _sweep_panel(ax, metric)
    figure.suptitle(f"{name}: distributions over {len(rows)} vehicles", fontsize=10)
    return figure
