"""A scripted reach -> grasp -> transfer episode drawn as a strip of frames (like the
paper's Fig. 1): the whole scene above, a close-up of the gripper below.

    python examples/world_strip.py [out.png]

No learning here: a proportional controller moves x first, then down onto the box
(the paper's elliptical approach, §3.1), the scripted grasp closes the fingers (§3.2),
and the same controller carries the box to the goal.
"""

import math
import sys

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from snnrl.results.figures import save
from snnrl.scene import render_world
from snnrl.world import CONTROL_DT, MAX_SPEED, World, clip


def toward(current, target, gain=0.6):
    """Proportional axis command in [-1, 1] that moves current towards target."""
    return clip(gain * (target - current) / (MAX_SPEED * CONTROL_DT), -1.0, 1.0)


def scripted_episode(start=(-0.35, 0.62), box=(0.15, 0.18, 0.03), goal=(-0.20, 0.48)):
    """Reach (x first, then down onto the box), grasp, carry to goal. Returns the world
    and frames (label, whole scene, close-up of the gripper) taken at the phase changes."""
    world = World(start, box)
    path, frames = [world.grasp_xy], []

    def snap(label):
        gx, gy = world.grasp_xy
        close_up = (gx - 0.09, gx + 0.09, gy - 0.06, gy + 0.09)
        frames.append((label, render_world(world, goal, path),
                       render_world(world, goal, path, view=close_up, size=(240, 200))))

    def move_to(x, y, tolerance, x_only=False):
        for _ in range(200):
            gx, gy = world.grasp_xy
            if math.hypot(x - gx, 0.0 if x_only else y - gy) <= tolerance:
                return
            world.step(toward(gx, x), 0.0 if x_only else toward(gy, y))
            path.append(world.grasp_xy)

    snap("start")
    bx, by, _ = world.box_pose
    move_to(bx, by, 0.001, x_only=True)       # x first,
    snap("x aligned")
    move_to(bx, by, 0.002)                    # then onto the box: the grasp pose
    snap("grasp pose")
    world.grasp()                             # close until both contacts fire
    snap("grasped")
    move_to(*goal, 0.005)                     # carry
    snap("at goal")
    return world, frames


def save_strip(path="world_strip.png"):
    """Save a PNG strip of `scripted_episode`; returns the path."""
    _, frames = scripted_episode()
    n = len(frames)
    fig = Figure(figsize=(3.2 * n, 5.6), dpi=100)
    FigureCanvasAgg(fig)
    for i, (label, scene, close_up) in enumerate(frames):
        top, bottom = fig.add_subplot(2, n, i + 1), fig.add_subplot(2, n, n + i + 1)
        top.imshow(scene)
        top.set_title(label, fontsize=10)
        bottom.imshow(close_up)
        top.axis("off")
        bottom.axis("off")
    fig.tight_layout()
    return save(fig, path)


if __name__ == "__main__":
    print(save_strip(sys.argv[1] if len(sys.argv) > 1 else "world_strip.png"))
