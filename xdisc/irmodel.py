"""Our own model of the MarXbot's 8 infrared units, calibrated to the reference's response figures.

The reference simulator reads sampled response tables that we do not ship.  We replace them by a
two-factor model fitted (least squares) to the figures in ``facts/swarm.md`` §10:

* **Distance.**  The response of the best-placed unit to a surface at gap ``g`` (mm between the
  robot's rim and the object's surface) is ``A(g) = 0.8794 (1 - (g - 6.505)/98.35)^1.9944``,
  zero beyond ~104.8 mm (walls).  Against another robot (a cylinder) the curve is the wall curve
  at ``g + 4`` mm, tapered linearly to zero between 80 and 90 mm.
* **Bearing.**  A unit that does not face the object sees it as if it were farther away: the
  response is ``A(g + h(o))`` where ``o`` is the bearing of the object measured from the unit's
  axis (degrees).  For robots ``h(o) = 0.02909 o^2`` mm (a bump ~110 degrees wide).  Walls are
  wide: ``h = 0`` on a plateau from 56.2 degrees towards the front of the robot to 68.6 degrees
  towards its rear, then ``0.906 (excess degrees)^2``.  "Towards the rear" is counter-clockwise
  for the units on the left side (centres at 22.5, 67.5, 112.5, 157.5 degrees) and clockwise for
  their mirror images on the right, so the robot is left/right symmetric.

Unit ``s`` is centred at ``22.5 + 45 (s - 4)`` degrees (counter-clockwise from the heading), as in
the reference: units 3 and 4 are the frontal pair.  Responses of all objects add up per unit and
the sum is clipped to 1 by the simulator.

Against the figures the model is within 0.012 everywhere (peak curves 0.001, dead-ahead curves
0.011, angular profiles 0.006); ``tests/test_xdisc.py`` checks 0.015.

:func:`build_tables` precomputes the model into the lookup tables the C code interpolates.
"""

from __future__ import annotations

import numpy as np

__all__ = ["GAP_STEP", "N_UNITS", "UNIT_CENTRES_DEG", "build_tables", "gap_response",
           "offset_penalty", "unit_response"]

N_UNITS = 8
UNIT_CENTRES_DEG = 22.5 + 45.0 * (np.arange(N_UNITS) - 4)
GAP_STEP = 0.25          # mm between entries of the distance tables
GAP_TABLE_END = 112.0    # mm: every response is exactly 0 beyond this

_A_SCALE, _A_OFFSET, _A_LENGTH, _A_POWER = 0.87942968, 6.5047625, 98.35103392, 1.99440619
_ROBOT_SHIFT, _ROBOT_TAPER_START, _ROBOT_TAPER_END = 4.0, 80.0, 90.0
_ROBOT_CURVATURE = 0.02908784                          # mm per degree^2
_WALL_FRONT_EDGE, _WALL_REAR_EDGE, _WALL_CURVATURE = 56.17258528, 68.63042258, 0.90621996
_PENALTY_CAP = 1000.0    # mm: "far away", keeps the tables finite


def gap_response(gap: np.ndarray | float, robot: bool) -> np.ndarray:
    """Best-unit response to a wall (``robot=False``) or a robot at surface gap ``gap`` mm."""
    g = np.asarray(gap, dtype=np.float64)
    if robot:
        taper = np.clip((_ROBOT_TAPER_END - g) / (_ROBOT_TAPER_END - _ROBOT_TAPER_START), 0, 1)
        return gap_response(g + _ROBOT_SHIFT, robot=False) * taper
    x = np.clip(1.0 - (g - _A_OFFSET) / _A_LENGTH, 0.0, None)
    return _A_SCALE * x ** _A_POWER


def offset_penalty(bearing_deg: np.ndarray | float, unit: int, robot: bool) -> np.ndarray:
    """Extra gap (mm) with which ``unit`` sees an object at ``bearing_deg`` from the heading."""
    o = (np.asarray(bearing_deg, dtype=np.float64) - UNIT_CENTRES_DEG[unit] + 180.0) % 360.0
    o = o - 180.0                          # offset from the unit's axis, counter-clockwise
    if robot:
        return np.minimum(_ROBOT_CURVATURE * o ** 2, _PENALTY_CAP)
    left_side = 0.0 < UNIT_CENTRES_DEG[unit] % 360.0 < 180.0
    rearward = o if left_side else -o      # positive = towards the robot's rear
    excess = np.clip(-_WALL_FRONT_EDGE - rearward, 0, None) + np.clip(
        rearward - _WALL_REAR_EDGE, 0, None)
    return np.minimum(_WALL_CURVATURE * excess ** 2, _PENALTY_CAP)


def unit_response(gap: float, bearing_deg: float, unit: int, robot: bool) -> float:
    """Model response (before clipping) of one unit to one object; the reference of the tables."""
    return float(gap_response(gap + offset_penalty(bearing_deg, unit, robot), robot))


def build_tables() -> dict[str, np.ndarray]:
    """Lookup tables for the C code.

    ``h_wall``/``h_robot``: (361, 8) offset penalties at bearings 0..360 degrees (row 360 repeats
    row 0 so interpolation needs no wrap); ``a_wall``/``a_robot``: distance responses at gaps
    ``0, GAP_STEP, ...`` up to ``GAP_TABLE_END`` where they are 0.  All float64, C-contiguous.
    """
    bearings = np.arange(361, dtype=np.float64)
    gaps = np.arange(0.0, GAP_TABLE_END + GAP_STEP / 2, GAP_STEP)
    tables = {}
    for name, robot in (("wall", False), ("robot", True)):
        h = np.stack([offset_penalty(bearings, u, robot) for u in range(N_UNITS)], axis=1)
        a = gap_response(gaps, robot)
        a[-1] = 0.0
        tables[f"h_{name}"] = np.ascontiguousarray(h)
        tables[f"a_{name}"] = np.ascontiguousarray(a)
    return tables
