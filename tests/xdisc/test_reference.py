"""The reference mode's rules that differ from the corrected ones, on hand-made scenes.

The replay of the recorded reference episodes (tests/xdisc/test_replay.py) checks the mode as
a whole; these tests pin single rules: the camera's sector swap for headings between 0 and the
sector, its dropped right-edge span and clipped left edge, radians and fractions; actions in
single precision and unclipped, the LED test; the order of moves and collisions; the battery
that goes negative (the 100th drain leaves -7.5e-16 and collects nothing); items taken in the
nest; the placement rules.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import assert_aggregation_start, closest_pair

from xdisc import RADIUS, Simulator, net_layout

FAR = [4000.0, 4600.0, 0.0]
STILL = [-1.0, 0.0, -1.0, -1.0]            # speed 0, LEDs off


def facing(observer, distance, world_angle, red=True):
    """A robot at ``distance`` from ``observer`` (x, y) in direction ``world_angle``, heading
    towards it (its red front half towards the observer)."""
    x = observer[0] + distance * math.cos(world_angle)
    y = observer[1] + distance * math.sin(world_angle)
    return [x, y, (world_angle + math.pi) % (2 * math.pi)]


def camera(simulation, heading, target, fov=120.0, units="radians"):
    s = Simulator("aggregation", nrobots=2, fov=fov, camera_units=units, simulation=simulation)
    s.set_nest(4500.0, 500.0)
    s.set_poses([[2500.0, 2500.0, heading], target])
    s.set_leds([False, True], [False, False])
    return s.sense()[0, 8:12]           # right red, right blue, left red, left blue


def test_sector_swap_for_headings_between_zero_and_the_sector():
    """For 0 < h < S the reference counts world angles [0, h] (just right of the heading) in
    the left sector; elsewhere, and in the corrected mode, they are on the right."""
    S = math.pi / 3
    for h in (0.5, 0.9):
        target = facing((2500.0, 2500.0), 600.0, h - 0.25)       # bearing -0.25: the right
        ref = camera("reference", h, target)
        assert ref[0] == 0.0 and ref[2] == pytest.approx(2 * math.atan(RADIUS / 600.0), 1e-3)
        cor = camera("corrected", h, target)
        assert cor[2] == 0.0 and cor[0] > 0.25
    for h in (S + 0.3, 2.0, 5.0):                                # no swap
        target = facing((2500.0, 2500.0), 600.0, h - 0.25)
        ref = camera("reference", h, target)
        assert ref[2] == 0.0 and ref[0] == pytest.approx(2 * math.atan(RADIUS / 600.0), 1e-3)


def test_span_straddling_the_right_edge_is_dropped_the_left_edge_clips():
    S, h = math.pi / 3, 3.0
    right_edge = facing((2500.0, 2500.0), 600.0, h - S + 0.05)   # starts clockwise of the edge
    assert camera("reference", h, right_edge)[0] == 0.0
    assert camera("corrected", h, right_edge)[0] > 0.1           # the part inside counts
    left_edge = facing((2500.0, 2500.0), 600.0, h + S - 0.05)    # ends beyond the left edge
    ref = camera("reference", h, left_edge)
    half = math.atan(RADIUS / 600.0)
    assert ref[2] == pytest.approx(0.05 + half, abs=2e-3)        # counted up to the edge


def test_camera_radians_and_fractions_of_the_sector():
    target = facing((2500.0, 2500.0), 400.0, 2.0 + 0.5)       # wholly in the left sector
    for fov in (90.0, 120.0):
        rad = camera("reference", 2.0, target, fov=fov)
        frac = camera("reference", 2.0, target, fov=fov, units="fraction")
        sector = math.pi / 4 if fov == 90.0 else math.pi / 3
        assert rad[2] == pytest.approx(2 * math.atan(RADIUS / 400.0), 1e-3)
        assert rad[2] == np.float32(rad[2])                      # single precision
        assert frac[2] == rad[2] / sector


def test_actions_in_single_precision_unclipped_and_the_led_test():
    s = Simulator("aggregation", nrobots=2, simulation="reference")
    s.set_nest(4500.0, 500.0)
    s.set_poses([[1000.0, 1000.0, 0.0], FAR])
    s.step(np.array([[2.0, 0.0, 1e-17, 0.3], STILL]))          # speed 2: 75 mm, not 50
    assert s.poses[0, 0] == pytest.approx(1075.0, abs=1e-9)
    assert s.leds[0].tolist() == [False, True]                   # 1 + (a - 1) / 2 > 0.5
    c = Simulator("aggregation", nrobots=2, simulation="corrected")
    c.set_nest(4500.0, 500.0)
    c.set_poses([[1000.0, 1000.0, 0.0], FAR])
    c.step(np.array([[2.0, 0.0, 1e-17, 0.3], STILL]))
    assert c.poses[0, 0] == pytest.approx(1050.0, abs=1e-9) and c.leds[0].tolist() == [True, True]
    s.set_poses([[1000.0, 1000.0, 0.0], FAR])
    a = 0.1234567891234
    s.step(np.array([[a, 0.0, -1.0, -1.0], STILL]))
    v = (float(np.float32(a)) + 1.0) / 2.0 * 500.0 * 0.1
    assert s.poses[0, 0] == 1000.0 + v * math.cos(0.0)           # the float32 action


@pytest.mark.parametrize("leader_first", [True, False])
def test_moves_one_by_one_against_the_stored_positions(leader_first):
    """A follower 10 mm behind a leader that drives away is free only when the leader has
    the lower index (it has moved already); else its move is undone."""
    s = Simulator("aggregation", nrobots=3, simulation="reference")
    s.set_nest(4500.0, 500.0)
    leader, follower = [1500.0 + 2 * RADIUS + 10.0, 1000.0, 0.0], [1500.0, 1000.0, 0.0]
    s.set_poses([leader, follower, FAR] if leader_first else [follower, leader, FAR])
    s.step(np.array([[1.0, 0.0, -1, -1], [1.0, 0.0, -1, -1], STILL]))
    f = s.poses[1 if leader_first else 0]
    if leader_first:
        assert f[0] == pytest.approx(1550.0, abs=1e-9)
    else:
        assert f[0] == pytest.approx(1500.0, abs=1e-9) and f[2] == 0.0


def test_undone_arcs_restore_the_heading_exactly_and_the_position_to_round_off():
    s = Simulator("aggregation", nrobots=2, simulation="reference")
    s.set_nest(4500.0, 500.0)
    rng = np.random.default_rng(2)
    residual = 0.0
    for _ in range(300):
        start = [RADIUS + rng.uniform(1.0, 20.0), rng.uniform(500, 4500), rng.uniform(2.2, 4.0)]
        s.set_poses([start, FAR])
        s.step(np.array([[1.0, rng.uniform(-0.9, 0.9), -1, -1], STILL]))
        p = s.poses[0]
        if abs(p[0] - start[0]) < 1e-6:                          # blocked by the wall
            assert p[2] == start[2]
            residual = max(residual, abs(p[0] - start[0]), abs(p[1] - start[1]))
    assert residual < 1e-9


def test_battery_goes_negative_and_the_hundredth_drain_collects_nothing():
    s = Simulator("foraging", nrobots=2, maxsteps=1000, simulation="reference")
    nest = (2500.0, 2500.0)
    # robot 0 far from the nest, 30 mm short of the next cell; robot 1 stays in the nest
    s.start([[1220.0, 1125.0, 0.0], [nest[0], nest[1], 0.0]], nest)
    energy, still = 1.0, np.array([STILL, STILL])
    for _ in range(99):
        s.step(still)
        energy -= 0.01
    assert s.battery[0] == energy == pytest.approx(0.0099999999999992, abs=1e-16)
    assert s.carried[0] == 1                     # the item of its cell, at step 1
    _, reward, done = s.step(np.array([[1.0, 0.0, -1, -1], STILL]))    # into a new cell
    assert s.poses[0, 0] > 1250.0 and s.food[4, 5]                    # its item stays
    assert s.battery[0] == energy - 0.01 == pytest.approx(-7.5e-16, rel=0.01)
    assert s.carried[0] == 1 and not done
    obs, _, _ = s.step(still)
    assert obs[0, 14] == np.float32(energy - 0.02) < 0                # never clipped


def test_items_of_the_nest_cells_are_taken_and_delivered():
    ref = Simulator("foraging", nrobots=1, maxsteps=10, simulation="reference")
    ref.start([[2510.0, 2510.0, 0.0]], (2500.0, 2500.0))
    rewards = [ref.step(np.array([STILL]))[1] for _ in range(3)]
    assert rewards == [0.0, 1.0, 0.0] and not ref.food[10, 10]
    cor = Simulator("foraging", nrobots=1, maxsteps=10, simulation="corrected")
    cor.set_nest(2500.0, 2500.0)
    cor.set_poses([[2510.0, 2510.0, 0.0]])
    assert [cor.step(np.array([STILL]))[1] for _ in range(3)] == [0.0] * 3


def test_all_dead_in_the_same_step_ends_the_episode():
    s = Simulator("foraging", nrobots=2, maxsteps=1000, simulation="reference")
    s.start([[800.0, 800.0, 0.0], [4200.0, 4200.0, 0.0]], (2500.0, 2500.0))
    done = [s.step(np.array([STILL, STILL]))[2] for _ in range(100)]
    assert not any(done[:99]) and done[99]                          # -7.5e-16 < 0: dead


def test_placement_rules():
    agg = Simulator("aggregation", nrobots=10, simulation="reference")
    forage = Simulator("foraging", nrobots=10, simulation="reference")
    r = agg.nest[2]
    assert r == 360.06577808748216
    for seed in range(40):
        agg.reset(seed)
        assert agg.nest[2] == r
        assert_aggregation_start(agg)
        forage.reset(seed)
        p, (nx, ny, nr) = forage.poses, forage.nest
        assert nr == 400.0 and 1000 <= nx <= 4000 and 1000 <= ny <= 4000
        assert np.all(np.abs(p[:, 0] - nx) <= 500) and np.all(np.abs(p[:, 1] - ny) <= 500)
        assert closest_pair(p) >= 175
    # after 100 draws the last one is kept, overlapping or not
    crowd = Simulator("foraging", nrobots=60, simulation="reference")
    crowd.reset(3)
    assert closest_pair(crowd.poses) < 175
    # the same seed, the same episode; the generator is GSL's taus2: the low 32 bits count
    agg.reset(7)
    first = agg.poses
    agg.reset(7 + 2**32)
    assert np.array_equal(agg.poses, first)


def test_aggregation_fitness_in_the_reference_order():
    s = Simulator("aggregation", nrobots=10, simulation="reference")
    c = Simulator("aggregation", nrobots=10, simulation="corrected")
    s.reset(5)
    c.set_nest(*s.nest)
    c.set_poses(s.poses)
    c.sense()
    assert s.aggregation_fitness() == pytest.approx(c.aggregation_fitness(), abs=1e-12)


@pytest.mark.parametrize("task", ["aggregation", "foraging"])
def test_inputs_kept_from_the_previous_sensing_equal_recomputed_ones(task):
    """Inputs kept while nothing within reach changed are the recomputed ones, bit for bit:
    half the robots stand still, the others move or only switch their LEDs."""
    kept, fresh = (Simulator(task, nrobots=10, simulation="reference") for _ in range(2))
    fresh.sensing_reuse = False
    rng = np.random.default_rng(11)
    leds = rng.uniform(-1.0, 1.0, (10, 2))
    for seed in (1, 2):
        obs_kept, obs_fresh = kept.reset(seed), fresh.reset(seed)
        assert np.array_equal(obs_kept, obs_fresh)
        for step in range(300):
            actions = rng.uniform(-1.0, 1.0, (10, 4))
            actions[:5, 0] = -1.0                       # speed 0: these stand still
            if step % 3:
                actions[5:, 0] = -1.0                   # the others move one step in three
            if step % 5:
                actions[:, 2:] = leds                   # the LEDs change one step in five
            else:
                leds = actions[:, 2:].copy()
            obs_kept, r_kept, done_kept = kept.step(actions)
            obs_fresh, r_fresh, done_fresh = fresh.step(actions)
            assert np.array_equal(obs_kept, obs_fresh), (seed, step)
            assert (r_kept, done_kept) == (r_fresh, done_fresh)
            if done_kept:
                break
    assert kept.camera_reused > 1000 and fresh.camera_reused == 0


@pytest.mark.parametrize("task", ["aggregation", "foraging"])
def test_large_swarm_identical_with_its_shortcuts_on_and_off(task):
    """40 robots in a crowd (many targets per observer): the camera targets sorted from their
    previous order, the spans and arcs scanned and the collisions tested on lanes give the
    same episodes, bit for bit, as the fresh insertion sort and the scalar loops."""
    runs = []
    for on in (True, False):
        sim = Simulator(task, nrobots=40, maxsteps=150, simulation="reference")
        params = np.random.default_rng(4).standard_normal(
            net_layout(sim.ninputs, 4, 2, 10, 1, 1)["nparams"])
        sim.sensing_reuse = sim.vector_sensing = on
        sim.reset(3)
        runs.append(sim.record(150, params=params))
    for key in runs[0]:
        assert np.array_equal(runs[0][key], runs[1][key]), key
