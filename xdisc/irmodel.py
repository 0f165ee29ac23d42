"""Our model of the MarXbot's 8 infrared units, fitted to the reference simulator's response.

The response of every unit to a wall and to another robot was measured by running the
reference simulator scene by scene (``xdisc/calibration/``: the scans, their conventions, and
``fit.py``, which turns them into the two compact tables read here).  Unit ``u`` (centred at
``22.5 + 45 (u - 4)`` degrees counter-clockwise from the heading; 3 and 4 are the frontal
pair) reads one object at surface gap ``g`` (mm, rim to wall or rim to rim) and bearing
``b`` (degrees, to the wall's nearest point or the other robot's centre) as

    max(0, amp_u(b) - slope_u(b) * max(g, floor))^2 * taper(g)

The measured response is, to 1e-4, the square of a straight line in gap, so a node of
bearing needs two numbers per unit: ``amp`` and ``slope``, every 2 degrees, interpolated
between nodes with the weight ``3t^2 - 2t^3`` (smooth, and level at the nodes, where the
reference's 2-degree bins are centred).  Walls read their 4 mm value below 4 mm (``floor``);
robots fade out between 80 and 92 mm (``taper``).  Walls light a flat-topped lobe of about
+-66 degrees around a unit's centre with steep edges, so a wall ahead lights four units;
a robot lights a rounded bump.  The robot response is left/right symmetric; the wall
response keeps the reference's asymmetry (up to 0.033: unit 4 reads a wall at its centre
as if 105 mm were the end of its range, unit 3 as if 98 mm).  Objects add up per unit and
the simulator clips the sum to 1.

:func:`build_tables` gives the tables the C code interpolates (``infrared.pxd``), and
:func:`response` the same formula in numpy.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

__all__ = ["FLOOR", "NODE_DEG", "N_NODES", "N_UNITS", "TAPER_STEP", "UNIT_CENTRES_DEG",
           "build_tables", "response", "sensing_range", "tables"]

CALIBRATION = Path(__file__).resolve().parent / "calibration"
N_UNITS = 8
UNIT_CENTRES_DEG = 22.5 + 45.0 * (np.arange(N_UNITS) - 4)
N_NODES = 180                     # nodes of bearing, every NODE_DEG degrees from 0
NODE_DEG = 360.0 / N_NODES
TAPER_STEP = 2.0                  # mm between the taper's entries
FLOOR = {"wall": 4.0, "robot": 0.0}
KINDS = ("wall", "robot")


@lru_cache(maxsize=1)
def _read() -> dict[str, np.ndarray]:
    lobes = _read_csv(CALIBRATION / "ir_lobes.csv")[:, 1:]
    taper = _read_csv(CALIBRATION / "ir_taper.csv")
    if lobes.shape != (N_NODES, 4 * N_UNITS) or taper.shape[1] != 3:
        raise ValueError(f"{CALIBRATION}: the IR tables have unexpected shapes "
                         f"{lobes.shape}, {taper.shape}")
    if taper[0, 0] != 0.0 or not np.allclose(np.diff(taper[:, 0]), TAPER_STEP):
        raise ValueError(f"{CALIBRATION / 'ir_taper.csv'}: gaps must run 0, 2, 4, ... mm")
    out = {}
    for n, kind in enumerate(KINDS):
        out[f"{kind}_amp"] = lobes[:, 16 * n:16 * n + 8]
        out[f"{kind}_slope"] = lobes[:, 16 * n + 8:16 * n + 16]
        out[f"{kind}_taper"] = taper[:, 1 + n]
    for a in out.values():
        a.setflags(write=False)
    return out


def _read_csv(path: Path) -> np.ndarray:
    """The numbers of a CSV file that starts with '#' comment lines and one line of names."""
    with path.open(encoding="utf-8") as f:
        lines = [line for line in f if not line.startswith("#")]
    return np.loadtxt(lines[1:], delimiter=",", ndmin=2)


def tables() -> dict[str, np.ndarray]:
    """The model's tables (read-only): ``{kind}_amp``, ``{kind}_slope`` (N_NODES, 8) and
    ``{kind}_taper`` (per TAPER_STEP mm from 0), for kind ``wall`` and ``robot``."""
    return _read()


def sensing_range(kind: str) -> float:
    """The gap (mm) from which an object of this kind reads 0 on every unit."""
    t = _read()
    amp, slope, taper = t[f"{kind}_amp"], t[f"{kind}_slope"], t[f"{kind}_taper"]
    lit = amp > 0
    lobe_end = float((amp[lit] / slope[lit]).max())
    # between two nodes amp - slope * g is a weighted mean of the nodes' lines: it is <= 0
    # once both are, so the farthest node zero bounds every bearing
    zero = np.nonzero(taper == 0)[0]
    taper_end = float(zero[0] * TAPER_STEP) if zero.size else np.inf
    return min(lobe_end, taper_end)


def response(gap: np.ndarray | float, bearing_deg: np.ndarray | float,
             kind: str) -> np.ndarray:
    """Readings of the 8 units (before clipping) to one ``kind`` object: shape (..., 8).

    ``gap`` and ``bearing_deg`` broadcast against each other.
    """
    t = _read()
    g, b = np.broadcast_arrays(np.asarray(gap, dtype=np.float64),
                               np.asarray(bearing_deg, dtype=np.float64))
    pos = np.mod(b, 360.0) / NODE_DEG
    i = np.minimum(np.floor(pos).astype(int), N_NODES - 1)
    f = pos - i
    w = (f * f * (3.0 - 2.0 * f))[..., None]
    nxt = (i + 1) % N_NODES
    amp = t[f"{kind}_amp"][i] * (1.0 - w) + t[f"{kind}_amp"][nxt] * w
    slope = t[f"{kind}_slope"][i] * (1.0 - w) + t[f"{kind}_slope"][nxt] * w
    gg = np.maximum(g, FLOOR[kind])
    taper = t[f"{kind}_taper"]
    tau = np.interp(gg, np.arange(taper.size) * TAPER_STEP, taper)
    x = np.maximum(amp - slope * gg[..., None], 0.0)
    return x * x * tau[..., None]


def build_tables() -> dict[str, np.ndarray]:
    """Lookup tables for the C code, float64 and C-contiguous.

    ``lobe_wall``/``lobe_robot``: (N_NODES + 1, 2, 8), per node of bearing the 8 units' amp
    then their slope (row N_NODES repeats row 0, so interpolation needs no wrap);
    ``taper_wall``/``taper_robot``: the taper per TAPER_STEP mm of gap from 0.
    """
    t = _read()
    out = {}
    for kind in KINDS:
        lobe = np.stack([t[f"{kind}_amp"], t[f"{kind}_slope"]], axis=1)
        out[f"lobe_{kind}"] = np.ascontiguousarray(np.concatenate([lobe, lobe[:1]]))
        out[f"taper_{kind}"] = np.ascontiguousarray(t[f"{kind}_taper"], dtype=np.float64)
    return out
