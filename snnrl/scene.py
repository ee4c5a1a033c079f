"""Drawing a World with matplotlib (Agg, no pyplot state): the scene of the paper's
Figs. 1 and 3, the frames of `render()` and of the episode animations.

The table top seen from above (design §2.1): the table and the joints' reach (dashed),
the x rail and carriage, the y arm, the palm and fingers (blue), the mirror linkage,
the box (pink), the grasp point (yellow +), and optionally a goal (green) and a path.

A scene is drawn from a *frame*, the moving parts' coordinates read once from a World
(`world_frame`): an episode recording keeps one per control step, and an animation
moves the artists of one drawing from frame to frame (`move_frame`) instead of
drawing the scene again.
"""

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from snnrl.world import FINGER_ABOVE, LEVER_HALF, RAIL_Y, TABLE, X_RANGE, Y_RANGE

BOX_COLOUR = "tab:pink"
GRIPPER_COLOUR = "#4a6fa5"
CARRIAGE_HALF = 0.03     # m, half-width of the x carriage as drawn


def world_vertices(shape):
    """A pymunk polygon's corners in world coordinates."""
    body = shape.body
    return [tuple(body.local_to_world(v)) for v in shape.get_vertices()]


def world_frame(world):
    """The moving parts of `world` as plain numbers, read once: the x carriage, the grasp
    point, the box's pose and corners, the palm and finger polygons, the linkage's ends."""
    return {"carriage_x": world.joints[0], "grasp": tuple(world.grasp_xy),
            "box_pose": tuple(world.box_pose), "box": world_vertices(world.box_shape),
            "gripper": [world_vertices(s) for s in list(world.ycar.shapes) + world.finger_shapes],
            "linkage": [tuple(world.lever.local_to_world((0, s * LEVER_HALF))) for s in (-1, 1)]}


def draw_frame(ax, frame, goal=None, path=None, view=None):
    """Draw a `world_frame` on ax (and a goal, a grasp-point path); view = (x0, x1, y0, y1)
    zooms in. Returns the moving artists, for `move_frame`."""
    x0, x1, y0, y1 = TABLE
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fc="#e8dcc4", ec="#8b7355", lw=2))
    ax.add_patch(Rectangle((X_RANGE[0], Y_RANGE[0]), X_RANGE[1] - X_RANGE[0],
                           Y_RANGE[1] - Y_RANGE[0], fill=False, ec="#b0a080", ls="--", lw=0.8))
    ax.plot([X_RANGE[0] - 0.05, X_RANGE[1] + 0.05], [RAIL_Y, RAIL_Y], color="#555", lw=4)
    artists = {"arm": ax.plot([], [], color="#777", lw=3)[0],
               "carriage": ax.add_patch(Rectangle((0, RAIL_Y - 0.015), 2 * CARRIAGE_HALF, 0.03, fc="#444")),
               "path": ax.plot([], [], color="tab:red", lw=1.0, alpha=0.8)[0]}
    if goal is not None:
        ax.add_patch(Circle(goal, 0.012, fc="tab:green", ec="darkgreen", alpha=0.8))
    artists["box"] = ax.add_patch(Polygon(frame["box"], fc=BOX_COLOUR, ec="k", lw=0.8))
    artists["gripper"] = [ax.add_patch(Polygon(p, fc=GRIPPER_COLOUR, ec="k", lw=0.6))
                          for p in frame["gripper"]]
    artists["linkage"] = ax.plot([], [], color="#223", lw=0.8, alpha=0.5)[0]
    artists["grasp"] = ax.plot([], [], marker="+", color="yellow", ms=6)[0]
    move_frame(artists, frame, path)
    vx0, vx1, vy0, vy1 = view or (x0 - 0.03, x1 + 0.03, y0 - 0.03, RAIL_Y + 0.04)
    ax.set_xlim(vx0, vx1)
    ax.set_ylim(vy0, vy1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return artists


def move_frame(artists, frame, path=None):
    """Put the artists of `draw_frame` where `frame` has the moving parts (and the path)."""
    q1, (gx, gy) = frame["carriage_x"], frame["grasp"]
    artists["arm"].set_data([q1, q1], [RAIL_Y, gy + FINGER_ABOVE])
    artists["carriage"].set_x(q1 - CARRIAGE_HALF)
    if path is not None and len(path) > 1:
        artists["path"].set_data(*np.asarray(path, float).T)
    artists["box"].set_xy(frame["box"])
    for patch, corners in zip(artists["gripper"], frame["gripper"]):
        patch.set_xy(corners)
    artists["linkage"].set_data(*zip(*frame["linkage"]))
    artists["grasp"].set_data([gx], [gy])


def draw_world(ax, world, goal=None, path=None, view=None):
    """Draw `world` on ax (and a goal, a grasp-point path); view = (x0, x1, y0, y1) zooms in."""
    return draw_frame(ax, world_frame(world), goal, path, view)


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
