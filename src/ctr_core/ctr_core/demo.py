"""`make demo` until the ROS stack lands: the model at home and on a snapping rotation sweep.

Prints the home tip, the equilibria of one multistable configuration, and writes a backbone
plot (PNG) into the output folder it names.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from ctr_core.robot import ForwardResult, Robot, load_robot

TUBE_COLOURS = ("tab:blue", "tab:red", "tab:green")


def draw_tubes(axes, robot: Robot, result: ForwardResult, label: str, alpha: float) -> None:
    """Draw the backbone coloured by the outermost tube present at each point."""
    points = result.backbone * 1e3
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    ends = (robot.lengths + result.joints[:3]) * 1e3
    for tube in range(3):
        start = ends[tube + 1] if tube < 2 else 0.0
        mask = (arc >= start - 1e-9) & (arc <= ends[tube] + 1e-9)
        if mask.sum() > 1:
            axes.plot(points[mask, 0], points[mask, 1], points[mask, 2],
                      color=TUBE_COLOURS[tube], linewidth=1.5 + 1.5 * tube, alpha=alpha,
                      label=f"tube {tube + 1} ({label})" if label else None)


def set_equal_axes(axes, points: np.ndarray) -> None:
    """Equal scale on the three axes, so bending reads true."""
    centre = (points.max(axis=0) + points.min(axis=0)) / 2
    radius = (points.max(axis=0) - points.min(axis=0)).max() / 2 + 1.0
    axes.set_xlim(centre[0] - radius, centre[0] + radius)
    axes.set_ylim(centre[1] - radius, centre[1] + radius)
    axes.set_zlim(max(0.0, centre[2] - radius), centre[2] + radius)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="outputs/demo",
                        help="output folder (default %(default)s)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    robot = load_robot()
    home = robot.forward(robot.home_joints)
    print(f"robot '{robot.description.name}': home (full extension) tip "
          f"{np.round(home.position * 1e3, 2).tolist()} mm, energy {home.energy * 1e3:.3f} mJ")

    q = np.array([-0.40, -0.35, -0.005, 0.0, 0.0, 0.0])
    print(f"equilibria at q = {q.tolist()} (m, rad), lowest energy first:")
    for result in robot.equilibria(q):
        print(f"  tip {np.round(result.position * 1e3, 2).tolist()} mm  energy "
              f"{result.energy * 1e3:7.3f} mJ  {'stable' if result.stable else 'unstable'}")

    # Sweep the inner tube's rotation with continuation until the branch folds and snaps.
    result = robot.forward(q)
    sweep = [result]
    snap_angle = None
    for step in range(1, 145):
        q = q.copy()
        q[3] += math.radians(5)
        result = robot.forward(q, warm_start=result.base_torsion)
        sweep.append(result)
        if result.snapped and snap_angle is None:
            snap_angle = 5 * step
    print("rotation sweep of tube 1 by 720 deg in 5 deg steps: "
          + (f"snapped at {snap_angle} deg" if snap_angle else "no snap"))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure = plt.figure(figsize=(10, 5))
    axes = figure.add_subplot(1, 2, 1, projection="3d")
    draw_tubes(axes, robot, home, "home", 1.0)
    set_equal_axes(axes, home.backbone * 1e3)
    axes.set_title("home configuration")
    axes.legend(fontsize=7)
    axes = figure.add_subplot(1, 2, 2, projection="3d")
    for index, result in enumerate(sweep[::12]):
        draw_tubes(axes, robot, result, "", 0.3 + 0.7 * index / 12)
    tips = np.array([result.position for result in sweep]) * 1e3
    axes.plot(tips[:, 0], tips[:, 1], tips[:, 2], "k.", markersize=2)
    set_equal_axes(axes, np.concatenate([result.backbone for result in sweep[::12]]) * 1e3)
    axes.set_title("tube 1 rotation sweep (tips: black)")
    for axes in figure.axes:
        axes.set_xlabel("x (mm)")
        axes.set_ylabel("y (mm)")
        axes.set_zlabel("z (mm)")
    path = out / "backbone.png"
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    print(f"backbone plot: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
