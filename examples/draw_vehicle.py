"""Draw the shipped aerial manipulator for the README: ``docs/images/vehicle.png``.

    python examples/draw_vehicle.py [--output PATH] [--q-arm DEG DEG] [--robot SOURCE]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

import aerialmanip
from aerialmanip import plots
from aerialmanip.model import shipped_urdf

DEFAULT_OUTPUT = Path(__file__).resolve().parent.parent / "docs" / "images" / "vehicle.png"
TITLE = "aerialmanip: the thesis's aerial manipulator"


def vehicle_figure(robot, q_arm_deg=(40.0, 30.0)) -> Figure:
    """An 800 x 600 px (at dpi 100) 3D view of the robot hovering at the origin."""
    fig = Figure(figsize=(8.0, 6.0), dpi=100)
    ax = fig.add_subplot(projection="3d", computed_zorder=False)  # translucent discs under the lines
    fig.subplots_adjust(left=0.0, right=0.96, bottom=0.03, top=0.90)
    q_arm = np.radians(np.asarray(q_arm_deg, dtype=float))[: robot.n_arm] if robot.n_arm else None
    q = robot.configuration(q_arm=q_arm)
    drawn = plots.draw_vehicle(ax, robot, q, axis_length=0.2, label_axes=True)
    if drawn.ee_W is not None:
        ax.text(*(drawn.ee_W + np.array([0.02, 0.0, -0.045])), "end effector", fontsize=9, color="#c0392b")
    for rotor, centre in zip(robot.rotors, drawn.rotor_centres_W):
        turn = "ccw" if rotor.spin > 0 else "cw"
        outward = centre * np.array([1.0, 1.0, 0.0]) / max(np.linalg.norm(centre[:2]), 1e-9)
        ax.text(*(centre + (plots.ROTOR_RADIUS + 0.06) * outward), f"{rotor.name}\n{turn}", fontsize=8,
                ha="center", va="center", color=plots.SPIN_COLOURS.get(rotor.spin, "0.3"), zorder=8)
    points = [drawn.rotor_centres_W, np.zeros((1, 3))] + ([drawn.ee_W[None]] if drawn.ee_W is not None else [])
    points = np.vstack(points)
    plots.equal_aspect_3d(ax, points, margin=0.2, zoom=1.12)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=20, azim=-68)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=5))
    shipped = robot.urdf_path == shipped_urdf()
    fig.suptitle(TITLE if shipped else f"aerialmanip: {robot.name}", fontsize=14, fontweight="bold", y=0.975)
    parts = [f"{robot.total_mass:.1f} kg"]
    if robot.rotors:
        parts.append(f"{len(robot.rotors)} rotors (blue ccw, orange cw)")
    if robot.n_arm:
        parts.append(f"{robot.n_arm}-DoF arm at q = ({', '.join(f'{a:g}°' for a in q_arm_deg[: robot.n_arm])})")
    fig.text(0.5, 0.915, "; ".join(parts), ha="center", fontsize=10, color="0.3")
    return fig


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="PNG to write (default: %(default)s)")
    parser.add_argument("--q-arm", type=float, nargs="+", default=[40.0, 30.0], metavar="DEG",
                        help="arm joint angles, degrees (default: 40 30)")
    parser.add_argument("--robot", default=None, help="URDF or example-robot-data name (default: the shipped vehicle)")
    args = parser.parse_args(argv)
    robot = aerialmanip.load(args.robot)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    vehicle_figure(robot, args.q_arm).savefig(args.output, dpi=100)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
