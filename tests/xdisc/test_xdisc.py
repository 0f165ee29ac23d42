"""The xdisc MarXbot simulator: kinematics, collisions, sensors, tasks, determinism.

Units: mm, radians, steps of 0.1 s.  Hand-placed configurations use ``set_poses`` /
``set_leds`` / ``set_nest`` followed by ``sense()``.
"""

import math
from functools import partial

import numpy as np
import pytest
from helpers import assert_aggregation_start, closest_pair

import xdisc
from xdisc import RADIUS

# the corrected rules (the reference mode's own tests: tests/xdisc/test_reference.py)
Simulator = partial(xdisc.Simulator, simulation="corrected")

R = RADIUS
FAR = [4000.0, 4000.0, 0.0]          # a parking spot for robots a test does not need
STILL = [-1.0, 0.0, -1.0, -1.0]      # speed 0, LEDs off


def sim2(task="aggregation", **kw):
    s = Simulator(task, nrobots=2, maxsteps=1000, **kw)
    s.set_nest(4500.0, 500.0)
    return s


def place(s, poses, red=None, blue=None):
    s.set_poses(poses)
    n = len(poses)
    s.set_leds(red if red is not None else [False] * n, blue if blue is not None else [False] * n)
    return s.sense()


def act(*rows):
    return np.array(rows, dtype=float)


# ---------------------------------------------------------------- kinematics
def test_straight_motion_is_50mm_per_step_at_full_speed():
    s = sim2()
    place(s, [[1000, 1000, math.pi / 3], FAR])
    s.step(act([1, 0, 0, 0], STILL))
    x, y, th = s.poses[0]
    assert x == pytest.approx(1000 + 50 * math.cos(math.pi / 3), abs=1e-9)
    assert y == pytest.approx(1000 + 50 * math.sin(math.pi / 3), abs=1e-9)
    assert th == pytest.approx(math.pi / 3, abs=1e-12)
    s.step(act([0, 0, 0, 0], STILL))                 # half speed
    assert np.hypot(*(s.poses[0, :2] - [x, y])) == pytest.approx(25.0, abs=1e-9)
    before = s.poses[0].copy()
    s.step(act([-1, 0, 0, 0], STILL))                # speed 0: no motion (never backwards)
    assert np.array_equal(s.poses[0], before)


@pytest.mark.parametrize("turn,sign", [(-1.0, 1.0), (1.0, -1.0)])
def test_spin_in_place(turn, sign):
    s = sim2()
    place(s, [[1000, 1000, 1.0], FAR])
    s.step(act([1, turn, 0, 0], STILL))
    x, y, th = s.poses[0]
    assert (x, y) == pytest.approx((1000, 1000), abs=1e-9)
    assert th == pytest.approx((1.0 + sign * 100.0 / 104.0) % (2 * math.pi), abs=1e-12)


def test_arc_pivots_on_the_left_wheel():
    # turn = -0.5 -> u = 0.25: left wheel still, right wheel 50 mm: rotation about the left wheel
    s = sim2()
    th0 = 0.3
    place(s, [[2000, 2000, th0], FAR])
    wheel = np.array([2000, 2000]) + 52 * np.array([math.cos(th0 + math.pi / 2),
                                                    math.sin(th0 + math.pi / 2)])
    for k in range(1, 6):
        s.step(act([1, -0.5, 0, 0], STILL))
        x, y, th = s.poses[0]
        assert np.hypot(x - wheel[0], y - wheel[1]) == pytest.approx(52.0, abs=1e-9)
        assert th == pytest.approx(th0 + k * 50 / 104, abs=1e-9)


def test_gentle_arc_matches_the_exact_circle():
    # speed 1, turn -0.25 -> u = 0.375: left = 25, right = 50 mm, radius 52 + 25/omega
    s = sim2()
    place(s, [[2500, 2500, 0.0], FAR])
    omega = 25.0 / 104.0
    rc = 25.0 / omega + 52.0
    s.step(act([1, -0.25, 0, 0], STILL))
    x, y, th = s.poses[0]
    assert th == pytest.approx(omega, abs=1e-12)
    assert x == pytest.approx(2500 + rc * math.sin(omega), abs=1e-9)
    assert y == pytest.approx(2500 + rc * (1 - math.cos(omega)), abs=1e-9)


# ---------------------------------------------------------------- collisions
def test_move_into_a_wall_is_undone_but_spinning_is_allowed():
    s = sim2()
    place(s, [[R + 30, 2500, math.pi], FAR])
    s.step(act([1, 0, 0, 0], STILL))                     # would end at gap -20
    assert s.poses[0] == pytest.approx([R + 30, 2500, math.pi], abs=1e-12)
    s.step(act([1, -1, 0, 0], STILL))                    # pure spin next to the wall
    assert s.poses[0, :2] == pytest.approx([R + 30, 2500], abs=1e-9)
    assert s.poses[0, 2] != pytest.approx(math.pi)


def test_robot_stops_short_of_the_wall():
    s = sim2()
    place(s, [[1000, 2500, math.pi], FAR])
    for _ in range(40):
        s.step(act([1, 0, 0, 0], STILL))
    x = s.poses[0, 0]
    assert R < x <= R + 50


def test_move_into_a_robot_is_undone_in_index_order():
    s = sim2()
    # robot 0 heads at robot 1 (gap 30); robot 1 drives away in the same step, but robot 0
    # moves first and is tested against robot 1's old position
    place(s, [[1000, 1000, 0.0], [1000 + 2 * R + 30, 1000, 0.0]])
    s.step(act([1, 0, 0, 0], [1, 0, 0, 0]))
    assert s.poses[0] == pytest.approx([1000, 1000, 0], abs=1e-12)
    assert s.poses[1, 0] == pytest.approx(1000 + 2 * R + 80)
    s.step(act([1, 0, 0, 0], STILL))                     # now there is room
    assert s.poses[0, 0] == pytest.approx(1050)


# ---------------------------------------------------------------- infrared
def ir_wall(gap, bearing_deg):
    """IR of a robot whose nearest wall (the left one, x = 0) is at gap and bearing."""
    s = sim2()
    obs = place(s, [[R + gap, 2500, math.pi - math.radians(bearing_deg)], FAR])
    return obs[0, :8]


def ir_robot(gap, bearing_deg):
    s = sim2()
    b = math.radians(bearing_deg)
    d = 2 * R + gap
    obs = place(s, [[2500, 2500, 0.0], [2500 + d * math.cos(b), 2500 + d * math.sin(b), 0.0]])
    return obs[0, :8]


# the reference simulator's tables (xdisc/reference/; tests/xdisc/test_xdisc_ir.py holds the
# lookup against the reference's own readings): a few of its landmarks
def test_ir_landmarks_of_the_measured_response():
    # a wall dead ahead at 10 mm lights four units, at 0-4 mm the frontal pair reads 0.925
    assert ir_wall(10.0, 0.0)[2:6] == pytest.approx([0.7803, 0.8186, 0.8186, 0.7803], abs=2e-3)
    assert ir_wall(0.0, 0.0)[3] == pytest.approx(0.9253, abs=2e-3)
    assert np.array_equal(ir_wall(0.0, 0.0), ir_wall(4.0, 0.0))     # clamped below 4 mm
    assert ir_wall(10.0, 0.0)[[0, 1, 6, 7]].tolist() == [0.0] * 4
    # a wall on the left lights units 4-7, one behind units 0, 1, 6, 7
    assert ir_wall(0.0, 90.0)[4:] == pytest.approx([0.909, 0.925, 0.925, 0.909], abs=2e-3)
    assert ir_wall(0.0, 90.0)[:4].tolist() == [0.0] * 4
    assert np.count_nonzero(ir_wall(0.0, 180.0)[[0, 1, 6, 7]]) == 4
    # unit 4's wall lobe: flat top from -42.5 to +90 degrees, steep edges
    for b in (-42.5, -20.0, 0.0, 45.0, 90.0):
        assert ir_wall(0.0, b)[4] > 0.90, b
    assert ir_wall(0.0, -50.0)[4] == pytest.approx(0.383, abs=0.01)
    assert ir_wall(0.0, 100.0)[4] == pytest.approx(0.081, abs=0.01)
    assert ir_wall(0.0, -60.0)[4] == ir_wall(0.0, 105.0)[4] == 0.0
    # a robot: a rounded bump on each unit, about what a wall reads 4 mm farther
    assert ir_robot(10.0, 0.0)[3:5] == pytest.approx([0.5271, 0.5271], abs=2e-3)
    assert ir_robot(0.0, 22.5)[4] == pytest.approx(0.9251, abs=2e-3)
    assert ir_robot(40.0, 22.5)[4] == pytest.approx(ir_wall(44.0, 22.5)[4], abs=2e-3)
    assert ir_robot(0.0, -40.0)[4] == ir_robot(0.0, 85.0)[4] == 0.0
    assert ir_robot(92.5, 22.5).sum() == 0.0 < ir_robot(88.0, 22.5)[4]


def test_ir_is_monotone_in_distance_and_zero_out_of_range():
    for bearing in (0.0, 22.5, 50.0, 100.0):
        wall = [ir_wall(g, bearing).sum() for g in np.arange(0.0, 110.0, 2.0)]
        robot = [ir_robot(g, bearing).sum() for g in np.arange(0.0, 100.0, 2.0)]
        assert np.all(np.diff(wall) <= 1e-12) and np.all(np.diff(robot) <= 1e-12)
        assert wall[-1] == 0.0 and robot[-1] == 0.0
    assert ir_wall(0.0, 0.0).sum() > 0 and ir_robot(0.0, 0.0).sum() > 0


def test_ir_is_left_right_symmetric_on_the_bins():
    # the reference's tables: robots exactly, walls to 0.033 (unit 4 reads a wall at its
    # centre a little more than unit 3 at its own); bearings 2k degrees are bin centres
    # (odd degrees are bin edges: +5 reads bin +6, -5 bin -4, so no symmetry there)
    mirror = [7, 6, 5, 4, 3, 2, 1, 0]     # unit u is centred at 22.5 + 45 (u - 4) degrees
    for bearing in (6.0, 22.5, 36.4, 70.0, 95.9, 140.0, 174.0):
        for gap in (0.0, 15.0, 40.0):
            left, right = ir_robot(gap, bearing), ir_robot(gap, -bearing)
            assert left == pytest.approx(right[mirror], abs=1e-9)
            left, right = ir_wall(gap + 4, bearing), ir_wall(gap + 4, -bearing)
            assert left == pytest.approx(right[mirror], abs=0.033)


def test_ir_adds_up_and_clips_to_one():
    s = Simulator("aggregation", nrobots=3)
    s.set_nest(4500, 4500)
    # along the left wall (heading +y) with a robot touching at bearing -20 degrees
    b = math.radians(70.0)
    alone = place(s, [[R + 2, 2500, math.pi / 2], FAR, [FAR[0], FAR[1] - 500, 0]])[0, :8]
    wall_only = alone[4]
    obs = place(s, [[R + 2, 2500, math.pi / 2],
                    [R + 2 + 2 * R * math.cos(b), 2500 + 2 * R * math.sin(b), 0],
                    [FAR[0], FAR[1] - 500, 0]])[0, :8]
    robot_only = ir_robot(0.0, -20.0)[4]
    assert wall_only > 0.9 and robot_only > 0.1
    assert obs[4] == 1.0                           # wall + robot > 1, clipped
    assert obs[3] == pytest.approx(min(1.0, alone[3] + ir_robot(0.0, -20.0)[3]), abs=1e-12)


# ---------------------------------------------------------------- camera
def camera(poses, red, blue, fov=90.0, units="fraction"):
    s = Simulator("aggregation", nrobots=len(poses), fov=fov, camera_units=units)
    s.set_nest(4500, 4500)
    return place(s, poses, red, blue)[0, 8:12]


def test_camera_sees_a_red_front_led_ahead_and_nothing_behind():
    d = 500.0
    width = 2 * math.asin(R / d)
    half = math.radians(45)
    ahead = camera([[1000, 1000, 0], [1000 + d, 1000, math.pi]], [0, 1], [0, 1])
    assert ahead == pytest.approx([width / 2 / half, 0, width / 2 / half, 0], abs=1e-9)
    facing_away = camera([[1000, 1000, 0], [1000 + d, 1000, 0.0]], [0, 1], [0, 1])
    assert facing_away == pytest.approx([0, width / 2 / half, 0, width / 2 / half], abs=1e-9)
    behind = camera([[1000, 1000, 0], [1000 - d, 1000, 0.0]], [0, 1], [0, 1])
    assert np.all(behind == 0)
    off = camera([[1000, 1000, 0], [1000 + d, 1000, math.pi]], [0, 0], [0, 0])
    assert np.all(off == 0)
    too_far = camera([[1000, 1000, 0], [2100, 1000, math.pi]], [0, 1], [0, 1])
    assert np.all(too_far == 0)


def test_camera_splits_front_and_rear_halves_seen_sideways():
    # the perceived robot heads +y (to our left): its front half is on our left
    obs = camera([[1000, 1000, 0], [1500, 1000, math.pi / 2]], [0, 1], [0, 1])
    assert obs[0] == 0 and obs[3] == pytest.approx(0, abs=1e-12)
    assert obs[1] > 0.1 and obs[2] > 0.1
    assert obs[1] == pytest.approx(obs[2], abs=1e-9)


def test_camera_occlusion_nearest_first():
    near, far = 400.0, 800.0
    half = math.radians(45)
    # a far blue robot exactly behind a near red one is hidden
    obs = camera([[1000, 1000, 0], [1000 + near, 1000, math.pi], [1000 + far, 1000, 0]],
                 [0, 1, 0], [0, 0, 1])
    w_near = 2 * math.asin(R / near)
    assert obs == pytest.approx([w_near / 2 / half, 0, w_near / 2 / half, 0], abs=1e-9)
    # a black (LEDs off) robot hides too
    obs = camera([[1000, 1000, 0], [1000 + near, 1000, math.pi], [1000 + far, 1000, math.pi]],
                 [0, 0, 1], [0, 0, 0])
    assert np.all(obs == 0)
    # offset to the left: only the part of the far robot not covered by the near one counts
    b_far = math.radians(12.0)
    obs = camera([[1000, 1000, 0], [1000 + near, 1000, math.pi],
                  [1000 + far * math.cos(b_far), 1000 + far * math.sin(b_far), math.pi]],
                 [0, 0, 1], [0, 0, 0])
    a_far = math.asin(R / far)
    visible = (b_far + a_far) - max(b_far - a_far, w_near / 2)
    assert obs[2] == pytest.approx(visible / half, abs=1e-9)
    assert obs[0] == 0


def test_camera_field_of_view_edge_and_option():
    d = 600.0
    a = math.asin(R / d)
    # centre exactly on the right edge of a 90 degree field: half its span is seen
    b = -math.radians(45)
    obs = camera([[1000, 1000, 0], [1000 + d * math.cos(b), 1000 + d * math.sin(b), b + math.pi]],
                 [0, 1], [0, 1])
    assert obs[0] == pytest.approx(a / math.radians(45), abs=1e-9)
    assert obs[2] == 0
    # the same robot is fully inside a 120 degree field
    obs = camera([[1000, 1000, 0], [1000 + d * math.cos(b), 1000 + d * math.sin(b), b + math.pi]],
                 [0, 1], [0, 1], fov=120.0)
    assert obs[0] == pytest.approx(2 * a / math.radians(60), abs=1e-9)


def test_camera_units_radians():
    # a robot straight ahead at d with its red front towards us spans 2 asin(R/d) radians,
    # split at our heading: half in each sector; as fractions, divided by the sector's width
    d = 600.0
    span = 2 * math.asin(R / d)
    ahead = [[1000, 1000, 0], [1000 + d, 1000, math.pi]]
    for fov in (90.0, 120.0):
        rad = camera(ahead, [0, 1], [0, 1], fov=fov, units="radians")
        assert rad == pytest.approx([span / 2, 0, span / 2, 0], abs=1e-12)
        frac = camera(ahead, [0, 1], [0, 1], fov=fov)
        assert frac == pytest.approx(rad / math.radians(fov / 2), abs=1e-15)
    # 30 degrees to the left of a robot heading 0.3 rad, heading away: its blue rear, whole
    th, b = 0.3, math.radians(30.0)
    left = [[1000, 1000, th], [1000 + d * math.cos(th + b), 1000 + d * math.sin(th + b), th + b]]
    rad = camera(left, [0, 1], [0, 1], fov=120.0, units="radians")
    assert rad == pytest.approx([0, 0, 0, span], abs=1e-12)
    # a touching robot 30 degrees to the left covers the whole 60-degree sector: pi / 3
    # radians, fraction 1
    near = [[1000, 1000, 0], [1000 + 2 * R * math.cos(b), 1000 + 2 * R * math.sin(b), math.pi]]
    assert camera(near, [0, 1], [0, 0], fov=120.0, units="radians")[2] == pytest.approx(
        math.pi / 3, abs=1e-12)
    assert camera(near, [0, 1], [0, 0], fov=120.0)[2] == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ValueError, match="camera_units"):
        Simulator("aggregation", camera_units="degrees")


# ---------------------------------------------------------------- ground, nest, fitness
def test_ground_unit_in_the_nest():
    s = sim2()
    s.set_nest(2000, 2000)
    nest_r = s.nest[2]
    assert nest_r == pytest.approx(R * (1 + 1 / math.sin(math.pi / 2)))
    obs = place(s, [[2000 + nest_r - 1, 2000, 0], [2000 + nest_r + 1, 2000 + 400, 0]])
    assert obs[:, 12].tolist() == [0.0, 0.0]
    assert obs[:, 13].tolist() == [1.0, 0.0]


def test_aggregation_fitness_hand_placed():
    s = Simulator("aggregation", nrobots=3, maxsteps=1)
    s.set_nest(1000, 1000)
    poses = [[1000, 1000, 0], [1300, 1000, 0], [3000, 3000, 0]]
    place(s, poses)
    pts = np.array(poses)[:, :2]
    diag = math.sqrt(2) * 5000
    d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    in_nest = np.hypot(*(pts - [1000, 1000]).T) < s.nest[2]
    expected = np.mean(in_nest + (1 - d.sum(1) / (2 * diag)))
    assert s.aggregation_fitness() == pytest.approx(expected, abs=1e-12)
    _, reward, done = s.step(act(STILL, STILL, STILL))      # maxsteps = 1: the last step
    assert done and reward == pytest.approx(expected, abs=1e-12)
    s2 = Simulator("aggregation", nrobots=3, maxsteps=3, nest_bonus=0.0, kdist=2.0)
    s2.set_nest(1000, 1000)
    place(s2, poses)
    assert s2.aggregation_fitness() == pytest.approx(2 * np.mean(1 - d.sum(1) / (2 * diag)))
    assert s2.step(act(STILL, STILL, STILL))[1:] == (0.0, False)   # 0 before the last step


def test_aggregation_nest_on_a_ring_of_ten_robots_scores_high():
    s = Simulator("aggregation", nrobots=10)
    s.set_nest(2500, 2500)
    ring = s.nest[2] - R - 1
    poses = [[2500 + ring * math.cos(a), 2500 + ring * math.sin(a), 0]
             for a in np.linspace(0, 2 * math.pi, 10, endpoint=False)]
    place(s, poses)
    assert s.in_nest.all()
    assert 1.9 < s.aggregation_fitness() < 2.0


def test_placement_rules():
    agg = Simulator("aggregation", nrobots=10)
    forage = Simulator("foraging", nrobots=10)
    for seed in range(20):
        agg.reset(seed)
        assert agg.nest[2] == pytest.approx(R * (1 + 1 / math.sin(math.pi / 10)))
        assert_aggregation_start(agg)
        forage.reset(seed)
        nx, ny, nr = forage.nest
        assert nr == 400 and 1000 <= nx <= 4000 and 1000 <= ny <= 4000
        assert forage.in_nest.all()
        assert closest_pair(forage.poses) >= 175
    big = Simulator("foraging", nrobots=40)
    big.reset(3)
    assert closest_pair(big.poses) >= 175      # the start disc grows, no overlaps


# ---------------------------------------------------------------- foraging bookkeeping
def test_battery_drains_outside_recharges_inside_and_is_clipped():
    s = Simulator("foraging", nrobots=1, maxsteps=1000)
    s.set_nest(1000, 1000)
    place(s, [[3000, 3000, 0]])
    obs = s.sense()
    assert obs[0, 14] == 1.0 and obs[0, 15] == 1.0
    for k in range(1, 120):
        obs, _, done = s.step(act(STILL))
        assert obs[0, 14] == pytest.approx(max(0.0, 1 - 0.01 * k), abs=1e-12)
        if k == 100:
            assert done                     # every battery is empty: the episode ends
            break
    s.set_battery([0.3])
    place(s, [[1000, 1000, 0]])
    obs, _, _ = s.step(act(STILL))
    assert obs[0, 14] == pytest.approx(0.99)    # recharged, then one step of drain


def test_food_pickup_and_delivery():
    s = Simulator("foraging", nrobots=1, maxsteps=1000)
    s.set_nest(1000, 1000)
    # start inside the nest, heading out along +x through cells of 250 mm
    place(s, [[1000, 1000, 0]])
    total, rewards = 0.0, []
    for _ in range(30):            # to x = 2500: cells x = 5..10 outside the nest (rim at 1400)
        _, r, _ = s.step(act([1, 0, -1, -1]))
        total += r
    assert total == 0.0
    carried = int(s.carried[0])
    assert s.poses[0, 0] == pytest.approx(2500)
    assert carried == 6
    assert not s.food[4, 5:11].any() and s.food[4, 4] and s.food[4, 11]   # [row y, column x]
    s.set_poses([[1000 + 300, 1000, math.pi]])   # back inside the nest
    s.sense()
    _, r, _ = s.step(act(STILL))
    rewards.append(r)
    assert rewards == [6.0] and s.carried[0] == 0 and s.delivered[0] == 6
    # items do not respawn, and nothing is collected inside the nest
    place(s, [[2400, 1000, 0]])
    s.step(act(STILL))
    assert s.carried[0] == 0
    # an empty battery collects nothing
    s.set_battery([0.0])
    place(s, [[3100, 3100, 0]])
    s.step(act(STILL))
    assert s.carried[0] == 0 and s.food[12, 12]


# ---------------------------------------------------------------- determinism
def test_reset_and_evaluate_are_deterministic_and_independent():
    a = Simulator("foraging", nrobots=10)
    b = Simulator("foraging", nrobots=10)
    params = np.random.default_rng(1).standard_normal(434) * 0.5
    fa, sa = a.evaluate(params, [11, 12])
    b.reset(99)                                   # another simulator in another state
    b.step(np.zeros((10, 4)))
    fb, sb = b.evaluate(params, [11, 12])
    assert np.array_equal(fa, fb) and sa == sb
    assert np.array_equal(a.reset(5), b.reset(5))
    assert np.array_equal(a.poses, b.poses)
    assert not np.array_equal(a.reset(6), b.reset(7))
    fc, _ = a.evaluate(params, [13, 14])
    assert not np.array_equal(fa, fc)


def test_evaluate_equals_stepping_with_a_numpy_reference_network():
    """The fused C controller against a small numpy re-implementation of the reference's
    fully recurrent network (biases first, then one row of weights per neuron)."""
    s = Simulator("aggregation", nrobots=10, maxsteps=60)
    ni, nh, no = 14, 10, 4
    params = np.random.default_rng(2).standard_normal(406) * 0.3
    bias, w = params[:nh + no], params[nh + no:].reshape(nh + no, ni + nh + no)
    fused, steps = s.evaluate(params, [21])
    obs = s.reset(21)
    act_ = np.zeros((10, ni + nh + no))
    total = 0.0
    for _ in range(60):
        act_[:, :ni] = obs
        act_[:, ni:] = np.tanh(act_ @ w.T + bias)
        obs, r, done = s.step(act_[:, ni + nh:])
        total += r
        if done:
            break
    assert steps == 60
    assert fused[0] == pytest.approx(total, abs=1e-9)


def test_fast_math_kernels_are_accurate():
    from xdisc.core import fast_math

    rng = np.random.default_rng(0)
    scale = rng.choice([1e-3, 1.0, 1e3], size=(2, 20000))
    y, x = rng.standard_normal((2, 20000)) * scale
    t = rng.standard_normal(20000) * 4
    atan, asin, tanh = fast_math(y, x, t)
    assert np.abs(atan - np.arctan2(y, x)).max() < 3e-13
    assert np.abs(asin - np.arcsin(np.clip(x, 0, 1))).max() < 3e-13
    assert np.abs(tanh - np.tanh(t)).max() < 5e-16
    edges = fast_math([0.0, 1.0, -1.0, 0.0], [1.0, 0.0, 0.0, -1.0], [0.0])[0]
    assert edges == pytest.approx([0, math.pi / 2, -math.pi / 2, math.pi], abs=1e-15)


def ray_cast_camera(poses, red, blue, fov_deg, cam_range=1000.0, nrays=40001):
    """Brute-force camera of robot 0: cast rays, colour each by the nearest disc it hits."""
    poses = np.asarray(poses, dtype=float)
    half = math.radians(fov_deg) / 2
    phi = np.linspace(-half, half, nrays)
    step = phi[1] - phi[0]
    c, th = poses[0, :2], poses[0, 2]
    u = np.stack([np.cos(th + phi), np.sin(th + phi)], axis=1)
    best = np.full(nrays, np.inf)
    colour = np.zeros(nrays, dtype=int)          # 0 none, 1 red, 2 blue
    for j in range(1, len(poses)):
        rel = poses[j, :2] - c
        if np.hypot(*rel) >= cam_range:
            continue
        b = u @ rel
        disc = b * b - (rel @ rel - R * R)
        t = np.where(disc >= 0, b - np.sqrt(np.maximum(disc, 0)), np.inf)
        t = np.where(t > 0, t, np.inf)
        hit = t < best
        q = c + np.where(np.isfinite(t), t, 0.0)[:, None] * u
        front = (q - poses[j, :2]) @ np.array([math.cos(poses[j, 2]), math.sin(poses[j, 2])]) > 0
        col = np.where(front, 1 if red[j] else 0, 2 if blue[j] else 0)
        best = np.where(hit, t, best)
        colour = np.where(hit, col, colour)
    right, left = phi < 0, phi >= 0
    return np.array([(colour[right] == 1).sum(), (colour[right] == 2).sum(),
                     (colour[left] == 1).sum(), (colour[left] == 2).sum()]) * step / half


def test_camera_matches_a_brute_force_ray_caster():
    rng = np.random.default_rng(5)
    seen = 0
    for trial in range(12):
        n = 7
        poses = [[2500.0, 2500.0, rng.uniform(0, 2 * math.pi)]]
        while len(poses) < n:                     # robots in front, not overlapping
            d = rng.uniform(2 * R + 5, 1100)
            b = poses[0][2] + rng.uniform(-1.2, 1.2)
            p = [2500 + d * math.cos(b), 2500 + d * math.sin(b), rng.uniform(0, 2 * math.pi)]
            if all(math.hypot(p[0] - q[0], p[1] - q[1]) > 2 * R + 2 for q in poses):
                poses.append(p)
        red, blue = rng.random(n) < 0.6, rng.random(n) < 0.6
        fov = [90.0, 120.0, 60.0][trial % 3]
        s = Simulator("aggregation", nrobots=n, fov=fov)
        s.set_nest(500, 500)
        got = place(s, poses, red, blue)[0, 8:12]
        expected = ray_cast_camera(poses, red, blue, fov)
        assert got == pytest.approx(expected, abs=5e-4), trial
        seen += expected.sum() > 0.05
    assert seen >= 10                             # the scenes do show coloured robots
