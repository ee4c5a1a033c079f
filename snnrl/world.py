"""The gantry world: a 2-DoF prismatic gantry with a two-finger gripper and a box,
simulated with pymunk in the plane of the table top (design §3).

Seen from above (design §2.1): the table is the simulation plane, gravity is off, the
fingers point towards -y and close along x, and advancing in -y onto the box plays
the part of coming down onto it. Units are SI (m, kg, s, N).

    y
    ^   ==========[x carriage]==========   x rail (joint 1, x in [-0.45, 0.45])
    |                  ||                  y arm  (joint 2, y in [0.00, 0.70])
    |               [ palm ]
    |               |      |               left / right finger (half-opening g)
    |               |  []  |               box, 50 mm, 0.2 kg
    +------------------------------------> x

Bodies and constraints (one builder function each, below):

- x carriage: GrooveJoint on a rail fixed to the table, limited to [-0.45, 0.45].
- y carriage (the gripper base): GrooveJoint on the x carriage, limited to [0, 0.70].
  Its origin is the grasp point, so joint 2's coordinate is the grasp point's y.
- drives: per axis a kinematic set-point body moving at the commanded velocity and a
  one-axis GrooveJoint with max_bias = 0 (a pure velocity constraint) and a force
  limit: a force-limited velocity servo. Command a in [-1, 1] -> a * 0.5 m/s.
- fingers: each on a GrooveJoint rail on the y carriage (half-opening 0 to 42.5 mm,
  2F-85-like). The left finger is driven by a set-point GrooveJoint whose max_force is
  the grip force and whose max_bias is the finger speed. The right finger mirrors the
  left through a linkage: a lever pivoted on the y carriage whose two ends slide in
  vertical grooves on the fingers, so x_right - x_c = -(x_left - x_c) exactly and a
  gripped box cannot drift sideways.
- box: table friction mu = 0.4 emulated top-down with a force-limited PivotJoint and
  GearJoint to the static body (pymunk's "tank" pattern); pad friction 1.0.
- a rim around the table (a modelling addition, larger than the gantry's reach) so a
  pushed box cannot leave the table; it touches only the box.

Sensing is polled once per control step after the last substep (no Python callbacks
during the step): per finger, contact with the box (bool) and the contact normal
force (N). Knock (design §2.2) and drop (design §2.3) detection are built on it:
`moved_beyond` and `World.lost_grip_steps`. `World.grasp` is the scripted grasp of
paper §3.2. snnrl.scene draws a World with matplotlib.

`python examples/world_strip.py` draws a scripted reach -> grasp -> transfer episode
as a strip of frames (like the paper's Fig. 1).
"""

import math

import pymunk

# ---- time (design §3) ---------------------------------------------------------------
DT = 1.0 / 240.0                 # physics step, s
SUBSTEPS = 12                    # physics steps per control step
CONTROL_DT = DT * SUBSTEPS       # control period, 0.05 s (20 Hz)
ITERATIONS = 10                  # solver iterations
COLLISION_SLOP = 5e-4            # m (pymunk's default 0.1 would be 10 cm)

# ---- gantry (paper §3) ------------------------------------------------------------
X_RANGE = (-0.45, 0.45)          # joint 1, m
Y_RANGE = (0.00, 0.70)           # joint 2 (= grasp point y), m
MAX_SPEED = 0.5                  # m/s at command 1
RAIL_Y = 0.92                    # y of the x rail (drawn above the table), m
X_MASS, Y_MASS = 1.0, 0.5        # carriages, kg
X_FORCE, Y_FORCE = 300.0, 150.0  # drive force limits, N (0 -> 0.5 m/s within one substep)

# ---- gripper (2F-85-like) -----------------------------------------------------------
OPENING_MAX = 0.0425             # largest half-opening g, m
FINGER_SPEED = 0.15              # m/s per finger (2F-85: 20-150 mm/s)
GRIP_FORCE = 100.0               # N, set-point force limit, shared by the two pads (2F-85: 20-235 N)
FINGER_MASS = 0.2                # kg (lighter fingers between the carriage and the box
                                 # strain the iterative solver: the pads sink into the box)
FINGER_WIDTH = 0.008             # m, finger thickness along x
PAD_BELOW = 0.020                # m, finger length below the fingertip point
FINGER_ABOVE = 0.065             # m, finger length above the fingertip point (to the palm);
                                 # the palm meets the box only 40 mm past its centre, so the
                                 # far-edge rule of design §2.4 (25 mm) acts first
PALM_HEIGHT = 0.012              # m
LEVER_HALF = 0.06                # m, half-length of the mirror lever
LEVER_Y = 0.035                  # m, lever pivot above the grasp point
LEVER_MASS = 0.05                # kg

# ---- box and table ------------------------------------------------------------------
BOX_SIZE = 0.05                  # m, side
BOX_MASS = 0.2                   # kg
TABLE_MU = 0.4                   # box-table friction
PAD_MU = 1.0                     # finger pad (and box) friction
GRAVITY = 9.81                   # m/s^2, only to size the table friction
TABLE = (-0.60, 0.60, -0.10, 0.85)   # rim x0, x1, y0, y1, m
# mean distance of a square's points from its centre: a/6 (sqrt 2 + ln(1 + sqrt 2))
FRICTION_ARM = BOX_SIZE / 6.0 * (math.sqrt(2.0) + math.log(1.0 + math.sqrt(2.0)))

# collision categories: the box touches the gripper and the rim; nothing else collides
BOX_CAT, GRIPPER_CAT, RIM_CAT = 0b001, 0b010, 0b100


def clip(v, lo, hi):
    """A float clipped to [lo, hi] (math on floats: no numpy on the physics' hot path)."""
    return lo if v < lo else hi if v > hi else v


# ---- geometry helpers used by the tasks ---------------------------------------------

def collinearity(left, right, box):
    """Eq. 2: c = 1/2 |det[[l_x - b_x, b_x - r_x], [l_y - b_y, b_y - r_y]]|, with r the
    right fingertip (design §2.6: the paper's text names the left finger twice)."""
    (lx, ly), (rx, ry), (bx, by) = left, right, box[:2]
    return 0.5 * abs((lx - bx) * (by - ry) - (bx - rx) * (ly - by))


def moved_beyond(ref, pose, max_shift, max_turn):
    """Knock test (design §2.2): True when pose (x, y, angle) is more than max_shift m or
    max_turn rad away from ref."""
    dx, dy = pose[0] - ref[0], pose[1] - ref[1]
    return dx * dx + dy * dy > max_shift * max_shift or abs(pose[2] - ref[2]) > max_turn


# ---- builders -----------------------------------------------------------------------

def _space():
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)            # top-down: the table carries the box (design §2.1)
    space.iterations = ITERATIONS
    space.collision_slop = COLLISION_SLOP
    return space


def _drive(space, body, axis, force):
    """Force-limited velocity servo on one axis: returns its kinematic set-point body."""
    setpoint = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    setpoint.position = body.position
    # the groove runs across the driven axis, so the joint constrains only that axis
    across = (0.0, 1.0) if axis == 0 else (1.0, 0.0)
    joint = pymunk.GrooveJoint(setpoint, body, (-across[0], -across[1]), across, (0, 0))
    joint.max_bias = 0.0                  # pure velocity constraint: no position servo
    joint.max_force = force               # the drive saturates here
    space.add(setpoint, joint)
    return setpoint


def _gantry(space, x, y):
    """The x carriage on its rail and the y carriage (gripper base) on the x carriage."""
    xcar = pymunk.Body(X_MASS, math.inf)  # infinite moment: carriages do not rotate
    xcar.position = (x, RAIL_Y)
    rail = pymunk.GrooveJoint(space.static_body, xcar,
                              (X_RANGE[0], RAIL_Y), (X_RANGE[1], RAIL_Y), (0, 0))
    ycar = pymunk.Body(Y_MASS, math.inf)
    ycar.position = (x, y)
    arm = pymunk.GrooveJoint(xcar, ycar, (0, Y_RANGE[0] - RAIL_Y),
                             (0, Y_RANGE[1] - RAIL_Y), (0, 0))
    palm = pymunk.Poly.create_box_bb(ycar, pymunk.BB(
        -OPENING_MAX - FINGER_WIDTH - 0.004, FINGER_ABOVE,
        OPENING_MAX + FINGER_WIDTH + 0.004, FINGER_ABOVE + PALM_HEIGHT))
    palm.filter = pymunk.ShapeFilter(categories=GRIPPER_CAT, mask=BOX_CAT)
    palm.friction = PAD_MU
    space.add(xcar, rail, ycar, arm, palm)
    return xcar, ycar


def _fingers(space, ycar, g):
    """Left (driven) and right (mirrored) fingers; returns bodies, shapes, the servo."""
    fingers, shapes = [], []
    for side in (-1.0, 1.0):
        body = pymunk.Body(FINGER_MASS, math.inf)
        body.position = (ycar.position.x + side * g, ycar.position.y)
        # the body's origin is the fingertip point: the middle of the inner pad
        x0, x1 = (-FINGER_WIDTH, 0.0) if side < 0 else (0.0, FINGER_WIDTH)
        shape = pymunk.Poly.create_box_bb(body, pymunk.BB(x0, -PAD_BELOW, x1, FINGER_ABOVE))
        shape.friction = PAD_MU
        shape.filter = pymunk.ShapeFilter(categories=GRIPPER_CAT, mask=BOX_CAT)
        lo, hi = (-OPENING_MAX, 0.0) if side < 0 else (0.0, OPENING_MAX)
        rail = pymunk.GrooveJoint(ycar, body, (lo, 0), (hi, 0), (0, 0))
        space.add(body, shape, rail)
        fingers.append(body)
        shapes.append(shape)
    left, right = fingers
    # the left finger's set-point: a groove across x at -g (moved by World.finger_target)
    servo = pymunk.GrooveJoint(ycar, left, (-g, -1.0), (-g, 1.0), (0, 0))
    servo.max_force = GRIP_FORCE          # squeezes with at most the grip force
    servo.max_bias = FINGER_SPEED         # closes/opens at most this fast
    servo.error_bias = (1.0 - 0.2) ** 240  # corrects 20 % of the error per substep
    # the linkage: the lever's ends (local (0, +-L)) slide in vertical grooves on the
    # fingers, so left x = -L sin(theta), right x = +L sin(theta) around the carriage
    lever = pymunk.Body(LEVER_MASS, pymunk.moment_for_segment(
        LEVER_MASS, (0, -LEVER_HALF), (0, LEVER_HALF), 0.002))
    lever.position = (ycar.position.x, ycar.position.y + LEVER_Y)
    lever.angle = math.asin(g / LEVER_HALF)
    pivot = pymunk.PivotJoint(ycar, lever, (0, LEVER_Y), (0, 0))
    to_left = pymunk.GrooveJoint(left, lever, (0, -1.0), (0, 1.0), (0, LEVER_HALF))
    to_right = pymunk.GrooveJoint(right, lever, (0, -1.0), (0, 1.0), (0, -LEVER_HALF))
    space.add(servo, lever, pivot, to_left, to_right)
    return left, right, shapes, servo, lever


def _box(space, x, y, angle):
    body = pymunk.Body(BOX_MASS, pymunk.moment_for_box(BOX_MASS, (BOX_SIZE, BOX_SIZE)))
    body.position = (x, y)
    body.angle = angle
    shape = pymunk.Poly.create_box(body, (BOX_SIZE, BOX_SIZE))
    shape.friction = PAD_MU
    shape.filter = pymunk.ShapeFilter(categories=BOX_CAT, mask=GRIPPER_CAT | RIM_CAT)
    # table friction seen from above: velocity constraints to the table that give way
    # at the Coulomb force mu m g and the matching torque (pymunk's "tank" pattern)
    slide = pymunk.PivotJoint(space.static_body, body, (x, y), (0, 0))
    slide.max_bias = 0.0                  # pure velocity constraint
    slide.max_force = TABLE_MU * BOX_MASS * GRAVITY
    turn = pymunk.GearJoint(space.static_body, body, 0.0, 1.0)
    turn.max_bias = 0.0                   # pure velocity constraint
    turn.max_force = TABLE_MU * BOX_MASS * GRAVITY * FRICTION_ARM
    space.add(body, shape, slide, turn)
    return body, shape


def _rim(space):
    x0, x1, y0, y1 = TABLE
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    for a, b in zip(corners, corners[1:] + corners[:1]):
        seg = pymunk.Segment(space.static_body, a, b, 0.005)
        seg.filter = pymunk.ShapeFilter(categories=RIM_CAT, mask=BOX_CAT)
        space.add(seg)


# ---- the world ----------------------------------------------------------------------

class World:
    """One gantry scene. Build a new World for every episode (pymunk's copy() is not
    bit-exact, design §3).

    start: (x, y) of the grasp point (= the joint positions); box: (x, y, yaw);
    opening: initial half-opening of the fingers, m.

    After construction and after every `step`, these plain attributes hold the state,
    read once from pymunk: `grasp_xy`, `left_xy`, `right_xy` (fingertip points),
    `joints` (q1, q2), `velocity` (end effector, m/s), `box_pose` (x, y, angle),
    `opening` (half-opening, m), `contact` (left, right) bools, `contact_force` (N),
    `lost_grip_steps` (consecutive control steps without both contacts), `time` (s).
    """

    def __init__(self, start=(0.0, 0.6), box=(0.0, 0.2, 0.0), opening=OPENING_MAX):
        g = clip(float(opening), 0.0, OPENING_MAX)
        self.space = _space()
        self.xcar, self.ycar = _gantry(self.space, float(start[0]), float(start[1]))
        self._xdrive = _drive(self.space, self.xcar, 0, X_FORCE)
        self._ydrive = _drive(self.space, self.ycar, 1, Y_FORCE)
        self.left, self.right, self.finger_shapes, self._servo, self.lever = \
            _fingers(self.space, self.ycar, g)
        self.box, self.box_shape = _box(self.space, *map(float, box))
        _rim(self.space)
        self._finger_target = g
        self._hits = []
        self.time = 0.0
        self.lost_grip_steps = 0
        self._sense()

    # -- actuation --

    @property
    def finger_target(self):
        """Half-opening set-point of the fingers, m, in [0, OPENING_MAX]."""
        return self._finger_target

    @finger_target.setter
    def finger_target(self, g):
        g = clip(float(g), 0.0, OPENING_MAX)
        if g != self._finger_target:
            self._finger_target = g
            self._servo.groove_a = (-g, -1.0)
            self._servo.groove_b = (-g, 1.0)

    def step(self, ax, ay):
        """One control step (SUBSTEPS physics steps) with axis commands in [-1, 1]."""
        (q1, q2), (u1, u2) = self.joints, self.velocity
        # clamp the command at the joint limits. pymunk moves a body with its previous
        # velocity before solving the new one, so the step ends at q + u DT + 11 v DT
        # and the next step's first substep adds v DT: q + u DT + 12 v DT stays inside.
        vx = clip(clip(ax, -1.0, 1.0) * MAX_SPEED, (X_RANGE[0] - q1 - u1 * DT) / CONTROL_DT,
                   (X_RANGE[1] - q1 - u1 * DT) / CONTROL_DT)
        vy = clip(clip(ay, -1.0, 1.0) * MAX_SPEED, (Y_RANGE[0] - q2 - u2 * DT) / CONTROL_DT,
                   (Y_RANGE[1] - q2 - u2 * DT) / CONTROL_DT)
        self._xdrive.velocity = (vx, 0.0)
        self._ydrive.velocity = (0.0, vy)
        step = self.space.step
        for _ in range(SUBSTEPS):
            step(DT)
        self.time += CONTROL_DT
        self._sense()

    # -- sensing --

    def _record(self, arbiter):
        # each_arbiter callback: pymunk swallows exceptions here, so only record
        self._hits.append((arbiter.shapes, arbiter.total_impulse, arbiter.normal))

    def _sense(self):
        """Read the state once (after the last substep) into plain attributes."""
        lx, ly = self.left.position
        rx, ry = self.right.position
        self.left_xy, self.right_xy = (lx, ly), (rx, ry)
        self.grasp_xy = (0.5 * (lx + rx), 0.5 * (ly + ry))
        self.opening = 0.5 * (rx - lx)
        self.joints = (self.xcar.position.x, self.ycar.position.y)
        self.velocity = tuple(self.ycar.velocity)
        bx, by = self.box.position
        self.box_pose = (bx, by, self.box.angle)
        # contacts of the last substep: arbiters on the box body
        self._hits.clear()
        self.box.each_arbiter(self._record)
        touch, force = [False, False], [0.0, 0.0]
        lshape, rshape = self.finger_shapes
        for (a, b), impulse, normal in self._hits:
            other = b if a is self.box_shape else a
            i = 0 if other is lshape else 1 if other is rshape else -1
            if i >= 0:
                touch[i] = True
                force[i] += abs(impulse.dot(normal)) / DT
        self.contact = (touch[0], touch[1])
        self.contact_force = (force[0], force[1])
        self.lost_grip_steps = 0 if touch[0] and touch[1] else self.lost_grip_steps + 1

    @property
    def holding(self):
        """Both fingers touch the box."""
        return self.contact[0] and self.contact[1]

    def _gripper_overlaps(self):
        """Contact sets of the gripper shapes that overlap the box. (space.shape_query,
        not Shape.shapes_collide: in pymunk 7.3.1 the latter asserts when apart.)"""
        gripper = set(self.finger_shapes) | set(self.ycar.shapes)
        return [hit.contact_point_set for hit in self.space.shape_query(self.box_shape)
                if hit.shape in gripper]

    def overlaps_box(self):
        """True when a finger or the palm overlaps the box (used to reject starts)."""
        return bool(self._gripper_overlaps())

    def penetration(self):
        """Deepest gripper-box overlap, m (0 when apart); a check for the tests."""
        return max([-p.distance for s in self._gripper_overlaps() for p in s.points],
                   default=0.0)

    # -- the scripted grasp (paper §3.2) --

    def grasp(self, max_steps=20, settle_steps=3, after_step=None):
        """Hold the gantry still and close the fingers (set-point 0: squeeze with the grip
        force) until both contact sensors fire, then settle for settle_steps control
        steps. Returns True when the box is held at the end. `after_step()`, if given,
        is called after every control step (an episode recording keeps the grasp's)."""
        self.finger_target = 0.0
        for _ in range(max_steps):
            self._still_step(after_step)
            if self.holding:
                break
        else:
            return False
        for _ in range(settle_steps):
            self._still_step(after_step)
        return self.holding

    def _still_step(self, after_step):
        self.step(0.0, 0.0)
        if after_step is not None:
            after_step()
