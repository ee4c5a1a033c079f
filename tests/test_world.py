"""Tests of the pymunk gantry world (design §3)."""

import math
from pathlib import Path

import numpy as np
import pytest

from snnrl import world as W


def test_space_settings_follow_the_spec():
    w = W.World()
    assert W.DT == 1 / 240 and W.SUBSTEPS == 12
    assert W.CONTROL_DT == pytest.approx(0.05)
    assert w.space.iterations == 10
    assert w.space.collision_slop == 5e-4
    assert tuple(w.space.gravity) == (0.0, 0.0)


def test_command_is_a_fraction_of_half_a_metre_per_second():
    w = W.World(start=(-0.3, 0.6))
    for _ in range(3):
        w.step(1.0, -0.5)
    assert w.velocity[0] == pytest.approx(0.5, abs=1e-3)
    assert w.velocity[1] == pytest.approx(-0.25, abs=1e-3)
    x0, y0 = w.grasp_xy
    w.step(1.0, -0.5)
    assert w.grasp_xy[0] - x0 == pytest.approx(0.5 * W.CONTROL_DT, abs=1e-4)
    assert w.grasp_xy[1] - y0 == pytest.approx(-0.25 * W.CONTROL_DT, abs=1e-4)


def test_commands_stop_at_the_joint_limits():
    w = W.World(start=(0.40, 0.65))
    for _ in range(10):
        w.step(1.0, 1.0)
    assert w.joints[0] == pytest.approx(W.X_RANGE[1], abs=1e-5)
    assert w.joints[1] == pytest.approx(W.Y_RANGE[1], abs=1e-5)
    for _ in range(40):
        w.step(-1.0, -1.0)
    assert w.joints[0] == pytest.approx(W.X_RANGE[0], abs=1e-5)
    assert w.joints[1] == pytest.approx(W.Y_RANGE[0], abs=1e-5)


def test_fingers_are_speed_limited_and_mirror_each_other():
    w = W.World(start=(0.1, 0.6), box=(-0.2, 0.1, 0.0))
    w.finger_target = 0.0
    prev = w.opening
    while w.opening > 1e-3:
        w.step(0.6, -0.3)                   # moving while closing
        assert prev - w.opening <= W.FINGER_SPEED * W.CONTROL_DT + 1e-4
        # the linkage: the fingertips stay symmetric about the carriage
        assert 0.5 * (w.left_xy[0] + w.right_xy[0]) == pytest.approx(w.joints[0], abs=1e-4)
        prev = w.opening
    assert w.finger_target == 0.0
    w.finger_target = 1.0                   # set-points are clipped to the 2F-85 range
    assert w.finger_target == W.OPENING_MAX


def test_scripted_grasp_holds_the_box_and_carries_it():
    w = W.World(start=(0.1, 0.3), box=(0.1, 0.3, 0.04))
    assert w.contact == (False, False) and w.contact_force == (0.0, 0.0)
    assert w.grasp()
    assert w.holding and w.contact == (True, True)
    # the pads share the grip force (the linkage balances them)
    assert sum(w.contact_force) == pytest.approx(W.GRIP_FORCE, rel=0.1)
    assert w.opening == pytest.approx(W.BOX_SIZE / 2, abs=1e-3)
    offset = np.subtract(w.box_pose[:2], w.grasp_xy)
    for ax, ay in [(1, 0), (0, 1), (-1, -1), (1, -1)] * 4:   # sharp reversals
        w.step(ax, ay)
        assert w.holding
    assert np.allclose(np.subtract(w.box_pose[:2], w.grasp_xy), offset, atol=2e-3)


def test_grasp_reports_failure_without_a_box_between_the_fingers():
    w = W.World(start=(0.3, 0.6), box=(-0.2, 0.2, 0.0))
    assert not w.grasp(max_steps=10)
    assert w.lost_grip_steps >= 10


def test_a_finger_pushes_the_box_and_the_knock_test_sees_it():
    w = W.World(start=(0.08, 0.2), box=(0.0, 0.2, 0.0))   # left finger 4.5 mm right of the box
    start = w.box_pose
    w.step(-0.5, 0.0)
    assert w.contact[0] and not w.contact[1] and w.contact_force[0] > 0.0
    assert W.moved_beyond(start, w.box_pose, 0.005, 0.1)
    assert not W.moved_beyond(start, start, 0.005, 0.1)
    assert W.moved_beyond((0, 0, 0), (0, 0, 0.11), 0.005, 0.1)
    assert not W.moved_beyond((0, 0, 0), (0.003, 0.003, 0.09), 0.005, 0.1)


def test_collinearity_is_eq2():
    # c = 1/2 |det[[l_x - b_x, b_x - r_x], [l_y - b_y, b_y - r_y]]|
    assert W.collinearity((-1.0, 0.0), (1.0, 0.0), (0.0, 0.0)) == 0.0
    l, r, b = (-1.0, 0.0), (1.0, 0.0), (0.3, 0.5)
    det = (l[0] - b[0]) * (b[1] - r[1]) - (b[0] - r[0]) * (l[1] - b[1])
    assert W.collinearity(l, r, b) == 0.5 * abs(det) == 0.5   # 1/2 base 2 * height 0.5
    assert W.collinearity((0.1, 0.2), (0.4, 0.3), (0.7, 0.4)) < 1e-15   # on one line


def test_twenty_thousand_random_actions_stay_physical():
    rng = np.random.default_rng(0)
    x0, x1, y0, y1 = W.TABLE
    steps = 0
    while steps < 20_000:
        if steps % 2000 == 0:
            w = W.World((rng.uniform(-0.45, 0.45), rng.uniform(0.3, 0.7)),
                        (rng.uniform(-0.4, 0.4), rng.uniform(0.05, 0.25), rng.uniform(-1, 1)))
        ax, ay, ag = rng.uniform(-1, 1, 3)
        w.finger_target = (ag + 1) / 2 * W.OPENING_MAX
        for _ in range(rng.integers(1, 15)):      # held actions reach the limits
            w.step(ax, ay)
            steps += 1
            q1, q2 = w.joints
            assert W.X_RANGE[0] - 1e-4 <= q1 <= W.X_RANGE[1] + 1e-4
            assert W.Y_RANGE[0] - 1e-4 <= q2 <= W.Y_RANGE[1] + 1e-4
            assert -5e-4 <= w.opening <= W.OPENING_MAX + 5e-4
            state = (*w.grasp_xy, *w.box_pose, *w.velocity, *w.contact_force)
            assert all(math.isfinite(v) for v in state)
            bx, by, _ = w.box_pose
            assert x0 < bx < x1 and y0 < by < y1          # the box stays on the table
            assert w.penetration() < 0.003                  # and never sinks into a finger


def test_same_actions_give_bit_identical_trajectories():
    def run():
        w = W.World((-0.2, 0.5), (0.0, 0.3, 0.02))
        rng = np.random.default_rng(7)
        trace = []
        for _ in range(200):
            ax, ay, ag = rng.uniform(-1, 1, 3)
            w.finger_target = (ag + 1) / 2 * W.OPENING_MAX
            w.step(ax, ay)
            trace.append((*w.grasp_xy, *w.box_pose, *w.velocity, *w.contact_force, w.opening))
        return trace

    assert run() == run()


def test_render_and_draw():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from snnrl.scene import draw_world, render_world
    w = W.World()
    image = render_world(w, goal=(0.2, 0.4))
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert image.std() > 0
    fig = Figure()
    FigureCanvasAgg(fig)
    draw_world(fig.add_subplot(), w, goal=(0.2, 0.4), path=[(0, 0.6), (0.1, 0.5)])


def test_moving_a_drawn_frame_draws_what_a_fresh_drawing_does():
    """The animations move one drawing's artists from frame to frame (scene.move_frame)."""
    from snnrl.scene import draw_frame, move_frame, render_figure, world_frame
    w = W.World((0.1, 0.5), (-0.1, 0.2, 0.3))
    before, path = world_frame(w), [w.grasp_xy]
    for _ in range(5):
        w.step(-0.6, -0.4)
        path.append(w.grasp_xy)
    after = world_frame(w)

    def moved(ax):
        move_frame(draw_frame(ax, before, goal=(0.2, 0.4), path=path[:1]), after, path)
    fresh = render_figure(lambda ax: draw_frame(ax, after, goal=(0.2, 0.4), path=path))
    np.testing.assert_array_equal(render_figure(moved), fresh)
    assert not np.array_equal(render_figure(lambda ax: draw_frame(ax, before, goal=(0.2, 0.4))), fresh)


def test_grasp_reports_each_control_step():
    w = W.World((0.0, 0.3), (0.0, 0.3, 0.0))
    times = []
    assert w.grasp(after_step=lambda: times.append(w.time))
    assert len(times) >= 4 and np.allclose(np.diff(times), W.CONTROL_DT)


def test_strip_of_a_scripted_episode(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "examples"))
    import world_strip
    world, frames = world_strip.scripted_episode()
    assert [label for label, _, _ in frames] == ["start", "x aligned", "grasp pose", "grasped", "at goal"]
    assert world.holding and math.dist(world.grasp_xy, (-0.20, 0.48)) <= 0.005
    assert all(scene.dtype == np.uint8 and close_up.ndim == 3 for _, scene, close_up in frames)
    world_strip.save_strip(tmp_path / "strip.png")
    assert (tmp_path / "strip.png").stat().st_size > 10_000


def test_the_render_draws_the_box_where_the_box_is():
    """Pixel level: the box's colour at the box centre, the table's colour away from it."""
    from matplotlib.colors import to_rgb

    from snnrl.scene import BOX_COLOUR, draw_world, render_figure
    w = W.World(start=(-0.3, 0.6), box=(0.2, 0.15, 0.0))
    where = {}

    def draw(ax):
        draw_world(ax, w)
        ax.apply_aspect()
        where["box"] = ax.transData.transform(w.box_pose[:2])
        where["empty"] = ax.transData.transform((-0.2, 0.1))   # table, nothing drawn there
    image = render_figure(draw, size=(480, 400))
    height = image.shape[0]
    for name, colour in (("box", BOX_COLOUR), ("empty", "#e8dcc4")):
        x, y = where[name]
        pixel = image[int(round(height - y)), int(round(x))] / 255.0
        np.testing.assert_allclose(pixel, to_rgb(colour), atol=0.02, err_msg=name)
