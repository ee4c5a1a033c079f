"""Drawing a World with matplotlib (Agg, no pyplot state): the scene of the paper's
Figs. 1 and 3, the frames of `render()` and of the episode animations.

The table top seen from above (SPEC §2.1): the table and the joints' reach (dashed),
the x rail and carriage, the y arm, the palm and fingers (blue), the mirror linkage,
the box (pink), the grasp point (yellow +), and optionally a goal (green) and a path.
"""

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from snnrl.world import FINGER_ABOVE, LEVER_HALF, RAIL_Y, TABLE, X_RANGE, Y_RANGE

BOX_COLOUR = "tab:pink"
GRIPPER_COLOUR = "#4a6fa5"


def world_vertices(shape):
    """A pymunk polygon's corners in world coordinates."""
    body = shape.body
    return [tuple(body.local_to_world(v)) for v in shape.get_vertices()]


def draw_world(ax, world, goal=None, path=None, view=None):
    """Draw `world` on ax (and a goal, a grasp-point path); view = (x0, x1, y0, y1) zooms in."""
    x0, x1, y0, y1 = TABLE
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fc="#e8dcc4", ec="#8b7355", lw=2))
    ax.add_patch(Rectangle((X_RANGE[0], Y_RANGE[0]), X_RANGE[1] - X_RANGE[0],
                           Y_RANGE[1] - Y_RANGE[0], fill=False, ec="#b0a080", ls="--", lw=0.8))
    q1, _ = world.joints
    gx, gy = world.grasp_xy
    ax.plot([X_RANGE[0] - 0.05, X_RANGE[1] + 0.05], [RAIL_Y, RAIL_Y], color="#555", lw=4)
    ax.plot([q1, q1], [RAIL_Y, gy + FINGER_ABOVE], color="#777", lw=3)
    ax.add_patch(Rectangle((q1 - 0.03, RAIL_Y - 0.015), 0.06, 0.03, fc="#444"))
    if path is not None and len(path) > 1:
        xs, ys = zip(*path)
        ax.plot(xs, ys, color="tab:red", lw=1.0, alpha=0.8)
    if goal is not None:
        ax.add_patch(Circle(goal, 0.012, fc="tab:green", ec="darkgreen", alpha=0.8))
    ax.add_patch(Polygon(world_vertices(world.box_shape), fc=BOX_COLOUR, ec="k", lw=0.8))
    for shape in list(world.ycar.shapes) + world.finger_shapes:
        ax.add_patch(Polygon(world_vertices(shape), fc=GRIPPER_COLOUR, ec="k", lw=0.6))
    ends = [world.lever.local_to_world((0, s * LEVER_HALF)) for s in (-1, 1)]
    ax.plot([e.x for e in ends], [e.y for e in ends], color="#223", lw=0.8, alpha=0.5)  # linkage
    ax.plot([gx], [gy], marker="+", color="yellow", ms=6)
    vx0, vx1, vy0, vy1 = view or (x0 - 0.03, x1 + 0.03, y0 - 0.03, RAIL_Y + 0.04)
    ax.set_xlim(vx0, vx1)
    ax.set_ylim(vy0, vy1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def render_figure(draw, size=(480, 400), dpi=100):
    """Call draw(ax) on a fresh Agg figure of size (W, H) pixels; return RGB uint8 (H, W, 3)."""
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    draw(ax)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def render_world(world, goal=None, path=None, view=None, size=(480, 400)):
    """RGB uint8 image (H, W, 3) of the scene, size = (W, H) pixels."""
    return render_figure(lambda ax: draw_world(ax, world, goal, path, view), size)
