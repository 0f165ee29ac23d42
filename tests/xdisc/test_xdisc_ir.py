"""xdisc's infrared units against the reference simulator's measured response.

``xdisc/calibration/`` holds the reference's readings of every unit, scene by scene: one robot
before a wall and one robot next to another, every 2 mm of gap and 2.5 degrees of bearing, and
a robot in a corner (two walls).  Each scene is set up here in xdisc as it was there, and
inputs 0-7 of the robot are compared with the readings.  Per scene the worst of the 8 units
counts; over gaps 0-100 mm and every bearing except the reference's 2-degree bin boundaries
(bearings of 5 + 10k degrees, where its round-off picked the bin), the 95th percentile of
that must be <= 0.03 and its mean <= 0.01, for walls and for robots.  ``pytest -s`` prints
the achieved figures (they are also recorded as properties of the tests).
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest
from helpers import ROOT

from xdisc import RADIUS, Simulator, irmodel

CALIBRATION = ROOT / "xdisc" / "calibration"
PARK = [4000.0, 4000.0, 0.0]         # the robot not under test, > 2 m away
P95, MEAN = 0.03, 0.01


def scan(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(gap_mm, bearing_deg, readings (n, 8)) of one of the scans."""
    data = np.loadtxt(CALIBRATION / name, delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1], data[:, 2:]


def sense(sim: Simulator, pose: list[float], other: list[float] = PARK) -> np.ndarray:
    sim.set_poses([pose, other])
    return sim.sense()[0, :8]


def wall_scene(sim: Simulator, gap: float, bearing: float) -> np.ndarray:
    """Robot 0 at (85 + gap, 2500), heading 180 - bearing degrees; the wall is x = 0."""
    return sense(sim, [RADIUS + gap, 2500.0, math.radians(180.0 - bearing)])


def robot_scene(sim: Simulator, gap: float, bearing: float) -> np.ndarray:
    """Robot 0 at (2500, 2500) heading 0; robot 1 at 170 + gap in the bearing's direction."""
    d, b = 2 * RADIUS + gap, math.radians(bearing)
    return sense(sim, [2500.0, 2500.0, 0.0], [2500.0 + d * math.cos(b),
                                              2500.0 + d * math.sin(b), 1.0])


SCENES = {"wall": ("ir_wall.csv", wall_scene), "robot": ("ir_robot.csv", robot_scene)}


@pytest.fixture(scope="module")
def sim() -> Simulator:
    s = Simulator("aggregation", nrobots=2)
    s.set_nest(4500.0, 500.0)
    return s


@pytest.fixture(scope="module")
def readings(sim):
    """Per kind: (gaps, bearings, reference readings, xdisc readings)."""
    out = {}
    for kind, (name, scene) in SCENES.items():
        gaps, bearings, ref = scan(name)
        ours = np.array([scene(sim, g, b) for g, b in zip(gaps, bearings, strict=True)])
        out[kind] = gaps, bearings, ref, ours
    return out


def bin_tie(bearing: np.ndarray) -> np.ndarray:
    return np.isclose(np.mod(np.abs(bearing) - 5.0, 10.0), 0.0)


@pytest.mark.parametrize("kind", ["wall", "robot"])
def test_scenes_match_the_measured_response(kind, readings, record_property):
    gaps, bearings, ref, ours = readings[kind]
    scene_err = np.abs(ours - ref).max(axis=1)
    err = scene_err[(gaps <= 100) & ~bin_tie(bearings)]
    p95, mean, worst = np.percentile(err, 95), err.mean(), err.max()
    ties = scene_err[(gaps <= 100) & bin_tie(bearings)].max()
    beyond = scene_err[gaps > 100].max()
    figures = {f"{kind}_p95": p95, f"{kind}_mean": mean, f"{kind}_max": worst,
               f"{kind}_max_at_bin_ties": ties, f"{kind}_max_beyond_100mm": beyond}
    for key, value in figures.items():
        record_property(key, round(float(value), 5))
    print(f"\n{kind}: {err.size} scenes, worst unit per scene: p95 {p95:.4f}, mean {mean:.4f}, "
          f"max {worst:.4f}; at bin ties max {ties:.4f}; gaps 102-150 mm max {beyond:.4f}")
    assert p95 <= P95 and mean <= MEAN
    assert worst <= 0.04                 # the steep wall edges, half a bin off its centre
    assert ties <= 0.13                  # the reference's round-off picks either bin there
    assert beyond <= 0.002               # walls fade out by 105 mm, robots by 92 mm


def test_corners_sum_then_clip(sim, readings, record_property):
    """Two walls: xdisc's corner is min(1, the sum of its own two single-wall readings), and
    within the sum of those readings' errors (+ the scans' rounding) of the reference's."""
    data = np.loadtxt(CALIBRATION / "ir_corner.csv", delimiter=",", skiprows=1)
    wall_gaps, wall_bearings, wall_ref, _ = readings["wall"]
    index = {(g, b): k for k, (g, b) in enumerate(zip(wall_gaps, wall_bearings, strict=True))}

    def ref_wall(gap: float, bearing: float) -> np.ndarray:
        b = (bearing + 180.0) % 360.0 - 180.0
        return wall_ref[index[(gap, 180.0 if b == -180.0 else b)]]

    worst, clipped = 0.0, 0
    for gx, gy, h, *ref in data:
        th = math.radians(h)
        corner = sense(sim, [RADIUS + gx, RADIUS + gy, th])
        x_wall = sense(sim, [RADIUS + gx, 2500.0, th])            # the wall x = 0 alone
        y_wall = sense(sim, [2500.0, RADIUS + gy, th])            # the wall y = 0 alone
        assert np.array_equal(corner, np.minimum(1.0, x_wall + y_wall))
        rx, ry = ref_wall(gx, 180.0 - h), ref_wall(gy, -90.0 - h)
        assert np.abs(np.minimum(1.0, rx + ry) - ref).max() <= 1.5e-4   # the scans agree
        err = np.abs(corner - ref)
        assert np.all(err <= np.abs(x_wall - rx) + np.abs(y_wall - ry) + 2e-4)
        worst = max(worst, float(err.max()))
        clipped += int(np.any(corner == 1.0))
    record_property("corner_max", round(worst, 5))
    print(f"\ncorner: {len(data)} scenes ({clipped} clipped), max |xdisc - reference| "
          f"{worst:.5f}")
    assert clipped >= 50


def test_the_kernel_computes_the_model_of_irmodel(sim):
    rng = np.random.default_rng(4)
    gaps = np.concatenate([rng.uniform(-5.0, 115.0, 20000), [0.0, 4.0, 80.0, 92.0, 105.0]])
    bearings = np.concatenate([rng.uniform(-7.0, 13.0, 20000), [0.0, math.pi, -math.pi,
                                                               2 * math.pi, 1e-300]])
    for kind in ("wall", "robot"):
        for lanes in (True, False):
            got = sim.ir_response(kind, gaps, bearings, lanes)
            want = irmodel.response(gaps, np.degrees(bearings), kind)
            assert np.abs(got - want).max() < 1e-12, (kind, lanes)
        assert np.all(got[gaps >= irmodel.sensing_range(kind)] == 0.0)


def test_fit_reproduces_the_committed_tables():
    spec = importlib.util.spec_from_file_location("ir_fit", CALIBRATION / "fit.py")
    fit = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fit)
    tables = fit.fit(CALIBRATION)
    assert fit.lobe_text(tables) == (CALIBRATION / fit.LOBE_FILE).read_text()
    assert fit.taper_text(tables) == (CALIBRATION / fit.TAPER_FILE).read_text()
    figures = fit.figures(tables, CALIBRATION)
    assert figures["wall_p95"] <= P95 and figures["robot_p95"] <= P95
