"""Fit xdisc's infrared model to the reference simulator's measured response.

Reads ``ir_wall.csv`` and ``ir_robot.csv`` (beside this file; see ``README.md``) and writes the
two compact tables xdisc reads at construction, ``ir_lobes.csv`` and ``ir_taper.csv``:

    python xdisc/calibration/fit.py            # rewrite the tables, print the fit's figures
    python xdisc/calibration/fit.py --check    # exit 1 if the committed tables differ

The model (see :mod:`xdisc.irmodel`): unit ``u`` reads an object at gap ``g`` and bearing
``b`` as ``max(0, amp_u(b) - slope_u(b) * max(g, floor))^2 * taper(g)``.  For every 2-degree
node of bearing (the reference reads its tables in 2-degree bins centred on even degrees)
and every unit, ``amp`` and ``slope`` are a weighted least-squares line through the square
roots of the measured readings against gap: the measured response is, to 1e-4, the square
of a straight line in gap, whose slope depends on the bearing for walls and is 1/105 mm for
robots.  Nodes the grid never sees (bins of ±(4 + 10k) degrees fall between its steps)
are the mean of their neighbours; nodes just outside a lobe continue its edge (capped at 0)
so that the edge falls to zero where the measurements say.  The robot scans are exactly
left/right symmetric, and so are their lines but for round-off: the two sides are averaged
(unit u at +b with unit 7 - u at -b) to make the model exactly symmetric.  The wall scans
are not (by up to 0.033), and the wall model keeps their asymmetry.
Robots fade out beyond 80 mm faster than the square law: ``taper`` is the least-squares
ratio of measured to modelled readings at each even gap (1 below 80 mm, 0 from the first
gap with no reading).  Walls read their 4 mm value below 4 mm (``floor``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
N_UNITS = 8
N_NODES = 180                 # bearing nodes every 2 degrees
NODE_DEG = 360.0 / N_NODES
TAPER_STEP = 2.0              # mm between taper entries
FLOOR = {"wall": 4.0, "robot": 0.0}
FIT_GAPS = {"wall": (4.0, 102.0), "robot": (0.0, 80.0)}   # where the square law holds
MIN_READING = 5e-4            # readings used in a fit (10x the CSV's rounding)
OUTSIDE = -0.5                # amp of nodes well outside a lobe (any value <= 0 reads 0)
LOBE_FILE = "ir_lobes.csv"
TAPER_FILE = "ir_taper.csv"
KINDS = ("wall", "robot")


def load_scan(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(gaps, bearings, readings[gap, bearing, unit]) of ``ir_wall.csv`` / ``ir_robot.csv``."""
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    gaps, bearings = np.unique(data[:, 0]), np.unique(data[:, 1])
    readings = data[:, 2:].reshape(len(gaps), len(bearings), N_UNITS)
    if not np.array_equal(data[:, 1].reshape(len(gaps), len(bearings))[0], bearings):
        raise ValueError(f"{path.name}: rows are not ordered by gap, then bearing")
    return gaps, bearings, readings


def bearing_node(bearing_deg: np.ndarray) -> np.ndarray:
    """The node (0..179, every 2 degrees from 0) whose bin the reference read at each bearing.

    Bins are centred on even degrees; a bearing on a bin boundary took the bin farther from 0
    when the scans were taken (see README.md).
    """
    b = np.asarray(bearing_deg, dtype=np.float64)
    return np.round((b + 1e-4 * np.sign(b)) / NODE_DEG).astype(int) % N_NODES


def _line_fit(g: np.ndarray, v: np.ndarray, slope: float | None) -> tuple[float, float]:
    """Weighted least squares of sqrt(v) = amp - slope * g (weights v: even rounding noise)."""
    s = np.sqrt(v)
    if slope is not None:
        return float(np.sum(v * (s + slope * g)) / np.sum(v)), slope
    x = np.stack([np.ones_like(g), -g], axis=1) * s[:, None]
    amp, fitted = np.linalg.lstsq(x, s * s, rcond=None)[0]
    return float(amp), float(fitted)


def fit_lobes(kind: str, gaps: np.ndarray, bearings: np.ndarray,
              readings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(amp, slope), each (N_NODES, 8): the square-law line of every node and unit."""
    lo, hi = FIT_GAPS[kind]
    use = (gaps >= lo) & (gaps <= hi)
    nodes = bearing_node(bearings)
    amp = np.full((N_NODES, N_UNITS), np.nan)        # nan: node never read
    slope = np.full((N_NODES, N_UNITS), np.nan)
    short = []
    for k in range(N_NODES):
        rows = np.nonzero(nodes == k)[0]
        if rows.size == 0:
            continue
        v = readings[:, rows[0], :]
        for u in range(N_UNITS):
            m = use & (v[:, u] >= MIN_READING)
            if m.sum() >= 3:
                amp[k, u], slope[k, u] = _line_fit(gaps[m], v[m, u], None)
            elif m.any():
                short.append((k, u, rows[0], m))
            else:
                amp[k, u] = -np.inf                  # read, and nothing there
    for k, u, row, m in short:                       # 1-2 readings: the neighbour's slope
        near = [(k + d) % N_NODES for d in (1, -1, 2, -2)]
        known = [slope[j, u] for j in near if np.isfinite(slope[j, u])]
        s = known[0] if known else float(np.nanmean(slope))
        amp[k, u], slope[k, u] = _line_fit(gaps[m], readings[m, row, u], s)
    if np.any(slope[np.isfinite(slope)] < 0):
        raise ValueError(f"{kind}: a negative slope (response growing with gap)")
    return _fill(amp, slope)


def _fill(amp: np.ndarray, slope: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nodes never read: mean of both neighbours; nodes outside a lobe: its edge continued."""
    amp, slope = amp.copy(), slope.copy()
    for u in range(N_UNITS):
        a, s = amp[:, u], slope[:, u]
        for k in np.nonzero(np.isnan(a))[0]:
            left, right = (k - 1) % N_NODES, (k + 1) % N_NODES
            if np.isfinite(a[left]) and np.isfinite(a[right]):
                a[k], s[k] = 0.5 * (a[left] + a[right]), 0.5 * (s[left] + s[right])
            else:
                a[k] = -np.inf
        out_a, out_s = a.copy(), s.copy()
        for k in np.nonzero(~np.isfinite(a))[0]:
            best = None
            for step in (1, -1):                     # an edge on either side
                j, jj = (k - step) % N_NODES, (k - 2 * step) % N_NODES
                if np.isfinite(a[j]):
                    edge = 2 * a[j] - a[jj] if np.isfinite(a[jj]) else 0.0
                    cand = (min(edge, 0.0), s[j])
                    best = cand if best is None or cand[0] > best[0] else best
            out_a[k], out_s[k] = best if best is not None else (OUTSIDE, np.nan)
        fallback = float(np.nanmean(out_s))
        out_s[np.isnan(out_s)] = fallback
        amp[:, u], slope[:, u] = out_a, out_s
    return amp, slope


def mirror(table: np.ndarray) -> np.ndarray:
    """Unit u at node k -> unit 7 - u at node -k (the robot seen in a mirror)."""
    k = np.arange(N_NODES)
    return table[(-k) % N_NODES][:, ::-1]


def symmetric(table: np.ndarray) -> np.ndarray:
    return 0.5 * (table + mirror(table))


def model(amp: np.ndarray, slope: np.ndarray, taper_gaps: np.ndarray, taper: np.ndarray,
          floor: float, gaps: np.ndarray, bearings: np.ndarray) -> np.ndarray:
    """Model readings[gap, bearing, unit] (numpy; the same formula as xdisc.irmodel)."""
    pos = np.mod(np.asarray(bearings, dtype=np.float64), 360.0) / NODE_DEG
    i = np.minimum(np.floor(pos).astype(int), N_NODES - 1)
    f = pos - i
    w = (f * f * (3.0 - 2.0 * f))[:, None]
    a = amp[i] * (1.0 - w) + amp[(i + 1) % N_NODES] * w
    s = slope[i] * (1.0 - w) + slope[(i + 1) % N_NODES] * w
    g = np.maximum(np.asarray(gaps, dtype=np.float64), floor)
    x = np.maximum(a[None] - s[None] * g[:, None, None], 0.0)
    return x * x * np.interp(g, taper_gaps, taper)[:, None, None]


def fit_taper(gaps: np.ndarray, bearings: np.ndarray, readings: np.ndarray, amp: np.ndarray,
              slope: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robots: the ratio of measured to square-law readings at each even gap beyond 80 mm."""
    end = FIT_GAPS["robot"][1]
    grid = np.arange(0.0, gaps.max() + TAPER_STEP / 2, TAPER_STEP)
    ones = np.ones_like(grid)
    law = model(amp, slope, grid, ones, FLOOR["robot"], gaps, bearings)
    taper = ones.copy()
    for n, g in enumerate(grid):
        if g <= end:
            continue
        k = int(np.nonzero(gaps == g)[0][0])
        p, v = law[k].ravel(), readings[k].ravel()
        m = p > 0.002
        taper[n] = float(np.sum(v[m] * p[m]) / np.sum(p[m] * p[m])) if m.any() else 0.0
        if not readings[k].any():
            taper[n] = 0.0
    taper = np.minimum.accumulate(np.clip(taper, 0.0, 1.0))
    last = int(np.nonzero(taper > 0)[0].max()) + 2          # keep one zero entry
    return grid[:last], taper[:last]


def fit(directory: Path = HERE) -> dict[str, np.ndarray]:
    """The model's tables from the scans in ``directory``: amp/slope per kind, taper per kind."""
    out: dict[str, np.ndarray] = {}
    scans = {kind: load_scan(directory / f"ir_{kind}.csv") for kind in KINDS}
    wall = scans["wall"][2]
    g = scans["wall"][0]
    if not (np.array_equal(wall[g == 0], wall[g == 4]) and np.array_equal(wall[g == 2],
                                                                        wall[g == 4])):
        raise ValueError("ir_wall.csv: readings below 4 mm are not those at 4 mm")
    for kind in KINDS:
        gaps, bearings, readings = scans[kind]
        amp, slope = fit_lobes(kind, gaps, bearings, readings)
        if kind == "robot":
            amp, slope = symmetric(amp), symmetric(slope)
        out[f"{kind}_amp"], out[f"{kind}_slope"] = amp, slope
    gaps, bearings, readings = scans["robot"]
    tg, tr = fit_taper(gaps, bearings, readings, out["robot_amp"], out["robot_slope"])
    out["taper_gap"] = tg
    out["robot_taper"] = tr
    out["wall_taper"] = np.ones_like(tg)
    return out


def lobe_text(tables: dict[str, np.ndarray]) -> str:
    cols = [f"{kind}_{q}{u}" for kind in KINDS for q in ("amp", "slope") for u in range(N_UNITS)]
    lines = ["# xdisc infrared model, written by fit.py from ir_wall.csv and ir_robot.csv "
             "(do not edit).",
             "# unit u, object at gap g mm and bearing b degrees (counter-clockwise from the "
             "heading):",
             "#   max(0, amp_u(b) - slope_u(b) * max(g, floor))^2 * taper(g), floor 4 mm "
             "(walls) / 0 (robots);",
             "# amp and slope per node of bearing (rows, every 2 degrees), interpolated "
             "between nodes",
             "# with the weight 3t^2 - 2t^3 (t: the fraction of the way to the next node).",
             "bearing_deg," + ",".join(cols)]
    for k in range(N_NODES):
        vals = [tables[f"{kind}_{q}"][k, u] for kind in KINDS for q in ("amp", "slope")
                for u in range(N_UNITS)]
        lines.append(f"{k * NODE_DEG:g}," + ",".join(f"{x:.9g}" for x in vals))
    return "\n".join(lines) + "\n"


def taper_text(tables: dict[str, np.ndarray]) -> str:
    lines = ["# xdisc infrared model, written by fit.py (do not edit): a factor of the gap (mm),",
             "# interpolated linearly; past the last row, the last value.",
             "gap_mm,wall,robot"]
    for g, w, r in zip(tables["taper_gap"], tables["wall_taper"], tables["robot_taper"],
                       strict=True):
        lines.append(f"{g:g},{w:.9g},{r:.9g}")
    return "\n".join(lines) + "\n"


def figures(tables: dict[str, np.ndarray], directory: Path = HERE) -> dict[str, float]:
    """p95 / mean / max over scenes (gaps 0-100 mm, bin-boundary bearings left out) of the
    worst unit's |model - measured|, for walls and robots."""
    out = {}
    for kind in KINDS:
        gaps, bearings, readings = load_scan(directory / f"ir_{kind}.csv")
        pred = model(tables[f"{kind}_amp"], tables[f"{kind}_slope"], tables["taper_gap"],
                     tables[f"{kind}_taper"], FLOOR[kind], gaps, bearings)
        tie = np.isclose(np.mod(np.abs(bearings) - 5.0, 10.0), 0.0)
        err = np.abs(pred - readings).max(axis=2)[gaps <= 100][:, ~tie].ravel()
        out.update({f"{kind}_p95": float(np.percentile(err, 95)),
                    f"{kind}_mean": float(err.mean()), f"{kind}_max": float(err.max())})
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="compare with the committed tables instead of writing them")
    args = parser.parse_args()
    tables = fit()
    texts = {LOBE_FILE: lobe_text(tables), TAPER_FILE: taper_text(tables)}
    if args.check:
        stale = [name for name, text in texts.items()
                 if not (HERE / name).exists() or (HERE / name).read_text() != text]
        for name in stale:
            print(f"{name} is not what fit.py gives: run python {Path(__file__).name}",
                  file=sys.stderr)
        return 1 if stale else 0
    for name, text in texts.items():
        (HERE / name).write_text(text)
    for key, value in figures(tables).items():
        print(f"{key:12s} {value:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
