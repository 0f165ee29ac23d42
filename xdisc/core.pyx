# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
"""Python face of the MarXbot swarm simulator: the step API and the fused evaluation.

:class:`Simulator` owns one world (no global state: create as many as you like).  Use it
step by step (``reset``/``step``, poses, LEDs, nest, battery, food: for inspection, plots,
tests and the Gymnasium environments) or run whole episodes with the controller network in C
(:meth:`Simulator.evaluate`, the GIL released, no Python per step).  ``simulation``
chooses the rules: ``"reference"`` (the paper's simulator, reproduced with its bugs; the
default) or ``"corrected"`` (``xdisc/README.md``).
"""

import math
from functools import lru_cache
from pathlib import Path

import numpy as np

cimport numpy as cnp
from libc.stdint cimport uint64_t

from xdisc.fastmath cimport (
    avx2_fma_usable, avx2_usable, avx512_usable, dense_lanes, dense_rows, exp_tab_entry,
    fast_asin, fast_atan2, tanh_rows, vexp_usable,
)
from xdisc.network cimport (
    NET_FEEDFORWARD, NET_FULLY_RECURRENT, Net, net_activate, net_reset, net_step,
)
from xdisc.infrared cimport (
    IR_BINS, IR_ROWS, IR_UNITS, ir_add_double, ir_bin_any, ir_entry, ir_robot_row, ir_wall_row,
)
from xdisc.camera cimport cam_trig, fmax as xd_fmax, fmin as xd_fmin
from xdisc.sincos cimport sincos_n
from xdisc.world cimport (
    FOOD_GRID, FORAGE_NEST_RADIUS, ROBOT_RADIUS, TASK_AGGREGATION, TASK_FORAGING,
    BATTERY_FULL, World, aggregation_fitness, episode_start, ref_aggregation_fitness,
    refresh_trig, sense_all, world_reset, world_step,
)

cnp.import_array()

TASKS = {"aggregation": TASK_AGGREGATION, "foraging": TASK_FORAGING}
NINPUTS = {"aggregation": 14, "foraging": 16}
NOUTPUTS = 4
CAMERA_UNITS = ("fraction", "radians")
SIMULATIONS = ("reference", "corrected")
RADIUS = ROBOT_RADIUS
#: The reference simulator's IR tables (walls, robots): float32 (50 rows, 180 bins, 8 units).
IR_TABLES = Path(__file__).resolve().parent / "reference" / "ir_tables.npz"


def ir_tables():
    """The reference's IR tables, ``{"wall": ..., "robot": ...}`` (read-only float32 arrays)."""
    with np.load(IR_TABLES, allow_pickle=False) as z:
        out = {k: np.ascontiguousarray(z[k], dtype=np.float32) for k in ("wall", "robot")}
    for a in out.values():
        if a.shape != (IR_ROWS, IR_BINS, IR_UNITS):
            raise ValueError(f"{IR_TABLES}: unexpected table shape {a.shape}")
        a.setflags(write=False)
    return out


@lru_cache(maxsize=1)
def packed_ir_tables():
    """The tables as infrared.pxd reads them: per kind the packed entries (50 * 180,) uint64
    and the distinct values (float32) they index (read-only; built once per process)."""
    out = {}
    for kind, table in ir_tables().items():
        values = np.unique(table)
        rows = table.reshape(-1, IR_UNITS)
        lit = rows != 0
        count = lit.sum(axis=1)
        # the first lit unit of each circular run (the lit units are one run, at most 4)
        starts = lit & ~np.roll(lit, 1, axis=1)
        if values[0] != 0.0 or values.size > 4096 or count.max() > 4 or np.any(
                starts.sum(axis=1) > 1):
            raise ValueError(f"{IR_TABLES}: the {kind} table does not pack")
        first = np.argmax(starts, axis=1)
        index = np.searchsorted(values, rows).astype(np.uint64)
        words = first.astype(np.uint64) | (count.astype(np.uint64) << np.uint64(3))
        k = np.arange(rows.shape[0])
        for m in range(4):
            part = index[k, (first + m) % IR_UNITS] * (count > m)
            words |= part << np.uint64(6 + 12 * m)
        words.setflags(write=False)
        values.setflags(write=False)
        out[kind] = words
        out[kind + "_values"] = values
    return out


cdef float* fptr(cnp.ndarray a):
    return <float*>cnp.PyArray_DATA(a)


cdef double* dptr(cnp.ndarray a):
    return <double*>cnp.PyArray_DATA(a)


cdef cnp.ndarray flat64(a):
    """``a`` as a C-contiguous 1-D float64 array (a view when it already is one)."""
    return np.ascontiguousarray(a, dtype=np.float64).ravel()


cdef class Simulator:
    """A MarXbot swarm in a walled square arena running ``task`` ("aggregation"/"foraging").

    Lengths in mm, angles in radians (``fov`` in degrees), one step = 0.1 s.  Observations
    are (nrobots, 14) for aggregation and (nrobots, 16) for foraging: IR units 0-7, camera
    [right red, right blue, left red, left blue], ground units 0-1 (1 = in the nest), and for
    foraging the battery level and a bias of 1.  The camera's two sectors (each half the
    field of view, split at the heading) report the part covered by red and by blue as a
    fraction of the sector (``camera_units="fraction"``) or in radians (``"radians"``, the
    reference simulator's scale).  Actions are
    (nrobots, 4) in [-1, 1]: speed, turn, red front LED (> 0 = on), blue rear LED.

    ``simulation="reference"`` (the default) follows the reference simulator's rules, bugs
    included: actions in single precision and not clipped, its camera (radians, double
    counting, its sector and edge rules), its battery (never clipped) and item rules, its
    placement; its camera values can exceed the sector and fractions are its radians divided
    by the sector.  ``"corrected"``: the rules of ``xdisc/README.md``.
    """

    cdef World w
    cdef readonly str task, camera_units, simulation
    cdef readonly int nrobots, ninputs, maxsteps
    cdef readonly double arena, fov, cam_range, nest_bonus, kdist
    cdef dict _buf
    cdef cnp.ndarray _actions
    cdef int _vexp
    cdef int _dense

    def __init__(self, str task="aggregation", int nrobots=10, int maxsteps=1000,
                 double arena=5000.0, double fov=90.0, double cam_range=1000.0,
                 double nest_bonus=1.0, double kdist=1.0, str camera_units="fraction",
                 str simulation="reference"):
        if simulation not in SIMULATIONS:
            raise ValueError(f"unknown simulation {simulation!r}; known: {', '.join(SIMULATIONS)}")
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; known: {', '.join(TASKS)}")
        if nrobots < (2 if task == "aggregation" else 1):
            raise ValueError(f"{task} needs at least {2 if task == 'aggregation' else 1} robots")
        if maxsteps < 1:
            raise ValueError("maxsteps must be >= 1")
        if not 0.0 < fov <= 180.0:
            raise ValueError("fov must be in (0, 180] degrees")
        if arena < 2500.0:
            raise ValueError("arena must be at least 2500 mm")
        if cam_range <= 0:
            raise ValueError("cam_range must be > 0")
        if camera_units not in CAMERA_UNITS:
            raise ValueError(f"unknown camera_units {camera_units!r}; known: "
                             f"{', '.join(CAMERA_UNITS)}")
        self.camera_units = camera_units
        self.simulation = simulation
        self.task = task
        self.nrobots = nrobots
        self.ninputs = NINPUTS[task]
        self.maxsteps = maxsteps
        self.arena, self.fov, self.cam_range = arena, fov, cam_range
        self.nest_bonus, self.kdist = nest_bonus, kdist
        n = nrobots
        b = {
            "x": np.zeros(n), "y": np.zeros(n), "th": np.zeros(n),
            "cth": np.zeros(n), "sth": np.zeros(n),
            "red": np.zeros(n, np.uint8), "blue": np.zeros(n, np.uint8),
            "in_nest": np.zeros(n, np.uint8), "battery": np.zeros(n, np.intc),
            "carried": np.zeros(n, np.intc), "delivered": np.zeros(n, np.intc),
            "food": np.zeros(FOOD_GRID * FOOD_GRID, np.uint8),
            "obs": np.zeros((n, self.ninputs)), "nb_idx": np.zeros(n * n, np.intc),
            "nb_d2": np.zeros(n * n), "nb_dx": np.zeros(n * n), "nb_dy": np.zeros(n * n),
            "nb_ang": np.zeros(n * n), "nb_count": np.zeros(n, np.intc),
            "occ_lo": np.zeros(n + 1), "occ_hi": np.zeros(n + 1),
            "cam_start": np.zeros(n + 1, np.intc), "cam_idx": np.zeros(n * n, np.intc),
        }
        b["tmp_idx"] = np.zeros(n, np.intc)
        for name in ("tmp_d2", "tmp_lx", "tmp_ly", "tmp_bear", "mv_th", "mv_rc", "mv_c", "mv_s"):
            b[name] = np.zeros(n)
        b["mv_turn"] = np.zeros(n, dtype=np.int8)
        for name in ("cam_d", "cam_lx", "cam_ly", "cam_bear", "cam_fx", "cam_fy",
                     "cam_s", "cam_beta", "cam_alpha", "cam_ux", "cam_uy", "cam_cpsi",
                     "cam_split"):
            b[name] = np.zeros(n * n)
        b.update(packed_ir_tables())
        b["energy"] = np.ones(n)
        b["act"] = np.zeros(n * NOUTPUTS)
        for name in ("key_m", "c_m", "s_m", "key_p", "c_p", "s_p", "key_0", "c_0", "s_0",
                     "key_nm", "c_nm", "s_nm", "key_np", "c_np", "s_np"):
            b["ht_" + name] = np.full(n, np.nan)
        cap = 16 * n + 16
        b["rc_pd2"] = np.zeros(n * n)
        b["rc_pth"] = np.zeros(n * n)
        b["rc_pal"] = np.zeros(n * n)
        npairs = n * (n - 1) // 2 + 4
        b["rc_pi"] = np.zeros(npairs, np.intc)
        b["rc_pj"] = np.zeros(npairs, np.intc)
        for name in ("pdx", "pdy", "ps"):
            b["rc_" + name] = np.zeros(npairs)
        b["rc_pk"] = np.full(n * n * 5, np.nan)
        b["rc_pa"] = np.zeros(n * n * 4)
        b["rc_tg"] = np.zeros(n, np.intc)
        b["rc_keep"] = np.zeros(n, np.uint8)
        b["rc_ord"] = np.zeros(n * n, np.intc)
        b["rc_nord"] = np.zeros(n, np.intc)
        b["rc_inl"] = np.zeros(n, np.uint8)
        for name in ("td", "tth", "tw", "mth", "mw"):
            b["rc_" + name] = np.zeros(n)
        b["rc_pd2_prev"] = np.zeros(n * n)
        b["rc_snap"] = np.full(n * 5, np.nan)
        for name in ("chg", "cam_ok", "ir_ok"):
            b["rc_" + name] = np.zeros(n, np.uint8)
        b["rc_pb_ok"] = np.zeros(n * n, np.uint8)
        b["rc_sc"] = np.zeros(cap, np.int8)
        b["rc_sl"] = np.zeros(cap)
        b["rc_su"] = np.zeros(cap)
        self._buf = b
        self._actions = np.zeros((n, NOUTPUTS))
        self._vexp = vexp_usable()
        self._dense = dense_lanes()
        cdef World* w = &self.w
        w.task = TASKS[task]
        w.reference = simulation == "reference"
        w.n = n
        w.ninputs = self.ninputs
        w.maxsteps = maxsteps
        w.step = 0
        w.arena = arena
        w.fov_half = 0.5 * fov * np.pi / 180.0
        w.cos_half = np.cos(w.fov_half)
        w.sin_half = np.sin(w.fov_half)
        w.sector = math.pi / (360.0 / fov)          # pi / 4.0 at fov 90, pi / 3.0 at 120
        w.cam_scale = 1.0
        if camera_units == "fraction":
            w.cam_scale = 1.0 / (w.sector if w.reference else w.fov_half)
        w.cam_range = cam_range
        w.nest_bonus = nest_bonus
        w.kdist = kdist
        if task == "aggregation":
            w.nest_r = ROBOT_RADIUS * (1.0 + 1.0 / math.sin((2.0 * math.pi) / (2.0 * n)))
        else:
            w.nest_r = FORAGE_NEST_RADIUS
        w.nest_x = w.nest_y = 0.5 * arena
        w.x = dptr(b["x"])
        w.y = dptr(b["y"])
        w.th = dptr(b["th"])
        w.cth = dptr(b["cth"])
        w.sth = dptr(b["sth"])
        w.red = <unsigned char*>cnp.PyArray_DATA(b["red"])
        w.blue = <unsigned char*>cnp.PyArray_DATA(b["blue"])
        w.in_nest = <unsigned char*>cnp.PyArray_DATA(b["in_nest"])
        w.battery = <int*>cnp.PyArray_DATA(b["battery"])
        w.energy = dptr(b["energy"])
        w.act = dptr(b["act"])
        w.carried = <int*>cnp.PyArray_DATA(b["carried"])
        w.delivered = <int*>cnp.PyArray_DATA(b["delivered"])
        w.food = <unsigned char*>cnp.PyArray_DATA(b["food"])
        w.obs = dptr(b["obs"])
        w.nb_idx = <int*>cnp.PyArray_DATA(b["nb_idx"])
        w.nb_d2 = dptr(b["nb_d2"])
        w.nb_dx = dptr(b["nb_dx"])
        w.nb_dy = dptr(b["nb_dy"])
        w.nb_ang = dptr(b["nb_ang"])
        w.nb_count = <int*>cnp.PyArray_DATA(b["nb_count"])
        w.vec = avx2_usable()
        w.wide = avx512_usable()
        w.cam_start = <int*>cnp.PyArray_DATA(b["cam_start"])
        w.tmp_idx = <int*>cnp.PyArray_DATA(b["tmp_idx"])
        w.tmp_d2 = dptr(b["tmp_d2"])
        w.tmp_lx = dptr(b["tmp_lx"])
        w.tmp_ly = dptr(b["tmp_ly"])
        w.tmp_bear = dptr(b["tmp_bear"])
        w.cam_idx = <int*>cnp.PyArray_DATA(b["cam_idx"])
        w.cam_d = dptr(b["cam_d"])
        w.cam_lx = dptr(b["cam_lx"])
        w.cam_ly = dptr(b["cam_ly"])
        w.cam_bear = dptr(b["cam_bear"])
        w.cam_fx = dptr(b["cam_fx"])
        w.cam_fy = dptr(b["cam_fy"])
        w.cam_s = dptr(b["cam_s"])
        w.cam_beta = dptr(b["cam_beta"])
        w.cam_alpha = dptr(b["cam_alpha"])
        w.cam_ux = dptr(b["cam_ux"])
        w.cam_uy = dptr(b["cam_uy"])
        w.cam_cpsi = dptr(b["cam_cpsi"])
        w.cam_split = dptr(b["cam_split"])
        w.occ_lo = dptr(b["occ_lo"])
        w.occ_hi = dptr(b["occ_hi"])
        w.mv_th = dptr(b["mv_th"])
        w.mv_rc = dptr(b["mv_rc"])
        w.mv_c = dptr(b["mv_c"])
        w.mv_s = dptr(b["mv_s"])
        w.mv_turn = <signed char*>cnp.PyArray_DATA(b["mv_turn"])
        w.ir.wall = <uint64_t*>cnp.PyArray_DATA(b["wall"])
        w.ir.robot = <uint64_t*>cnp.PyArray_DATA(b["robot"])
        w.ir.wall_values = fptr(b["wall_values"])
        w.ir.robot_values = fptr(b["robot_values"])
        w.ht.key_m = dptr(b["ht_key_m"])
        w.ht.c_m = dptr(b["ht_c_m"])
        w.ht.s_m = dptr(b["ht_s_m"])
        w.ht.key_p = dptr(b["ht_key_p"])
        w.ht.c_p = dptr(b["ht_c_p"])
        w.ht.s_p = dptr(b["ht_s_p"])
        w.ht.key_0 = dptr(b["ht_key_0"])
        w.ht.c_0 = dptr(b["ht_c_0"])
        w.ht.s_0 = dptr(b["ht_s_0"])
        w.ht.key_nm = dptr(b["ht_key_nm"])
        w.ht.c_nm = dptr(b["ht_c_nm"])
        w.ht.s_nm = dptr(b["ht_s_nm"])
        w.ht.key_np = dptr(b["ht_key_np"])
        w.ht.c_np = dptr(b["ht_c_np"])
        w.ht.s_np = dptr(b["ht_s_np"])
        w.rc.n = n
        w.rc.x = w.x
        w.rc.y = w.y
        w.rc.h = w.th
        w.rc.red = w.red
        w.rc.blue = w.blue
        w.rc.S = w.sector
        w.rc.range2 = cam_range * cam_range
        w.rc.ht = &w.ht
        w.rc.pd2 = dptr(b["rc_pd2"])
        w.rc.pth = dptr(b["rc_pth"])
        w.rc.pal = dptr(b["rc_pal"])
        w.rc.pi_ = <int*>cnp.PyArray_DATA(b["rc_pi"])
        w.rc.pj_ = <int*>cnp.PyArray_DATA(b["rc_pj"])
        w.rc.pdx = dptr(b["rc_pdx"])
        w.rc.pdy = dptr(b["rc_pdy"])
        w.rc.ps = dptr(b["rc_ps"])
        w.rc.vec = avx2_usable()
        w.rc.pk = dptr(b["rc_pk"])
        w.rc.pa = dptr(b["rc_pa"])
        w.rc.tg = <int*>cnp.PyArray_DATA(b["rc_tg"])
        w.rc.td = dptr(b["rc_td"])
        w.rc.ord = <int*>cnp.PyArray_DATA(b["rc_ord"])
        w.rc.nord = <int*>cnp.PyArray_DATA(b["rc_nord"])
        w.rc.inl = <unsigned char*>cnp.PyArray_DATA(b["rc_inl"])
        w.rc.tth = dptr(b["rc_tth"])
        w.rc.tw = dptr(b["rc_tw"])
        w.rc.keep = <unsigned char*>cnp.PyArray_DATA(b["rc_keep"])
        w.rc.mth = dptr(b["rc_mth"])
        w.rc.mw = dptr(b["rc_mw"])
        w.rc.cap = cap
        w.rc.sc = <signed char*>cnp.PyArray_DATA(b["rc_sc"])
        w.rc.sl = dptr(b["rc_sl"])
        w.rc.su = dptr(b["rc_su"])
        w.rc.n_targets = w.rc.n_kept = w.rc.n_exact = w.rc.n_reused = 0
        w.rc.pd2_prev = dptr(b["rc_pd2_prev"])
        w.rc.snap = dptr(b["rc_snap"])
        w.rc.chg = <unsigned char*>cnp.PyArray_DATA(b["rc_chg"])
        w.rc.cam_ok = <unsigned char*>cnp.PyArray_DATA(b["rc_cam_ok"])
        w.rc.ir_ok = <unsigned char*>cnp.PyArray_DATA(b["rc_ir_ok"])
        w.rc.pb_ok = <unsigned char*>cnp.PyArray_DATA(b["rc_pb_ok"])
        w.rc.reuse = 1
        side = int(np.ceil(np.sqrt(n)))              # a tidy grid until the first reset
        for i in range(n):
            b["x"][i] = arena * ((i % side) + 0.5) / side
            b["y"][i] = arena * ((i // side) + 0.5) / side
        w.nest_x = w.nest_y = 0.5 * arena
        episode_start(w)

    # ------------------------------------------------------------------ step API
    def reset(self, seed):
        """Start an episode from ``seed`` (an integer, 0..2^64-1); return the observation."""
        cdef uint64_t s = <uint64_t>(int(seed) & 0xFFFFFFFFFFFFFFFF)
        cdef int rc
        with nogil:
            rc = world_reset(&self.w, s)
        if rc != 0:
            raise RuntimeError(f"cannot place {self.nrobots} robots in this arena")
        return self.observation

    def step(self, actions):
        """Advance one step; ``actions`` (nrobots, 4).  Returns (observation, reward, done)."""
        a = np.ascontiguousarray(actions, dtype=np.float64)
        if a.shape != (self.nrobots, NOUTPUTS):
            raise ValueError(f"actions must have shape ({self.nrobots}, {NOUTPUTS}), "
                             f"got {a.shape}")
        cdef double reward = 0.0
        cdef bint done
        cdef double* p = dptr(a)
        with nogil:
            done = world_step(&self.w, p, &reward)
        return self.observation, reward, bool(done)

    def sense(self):
        """Recompute the observation from the current state (after ``set_*``); return it."""
        refresh_trig(&self.w)
        sense_all(&self.w)
        return self.observation

    @property
    def observation(self):
        """Copy of the current observation, (nrobots, ninputs)."""
        return self._buf["obs"].copy()

    @property
    def vector_tanh(self):
        """Whether the fused network computes tanh on lanes (4: AVX2 + FMA, 8: AVX-512F;
        libm-identical).

        True when this CPU and libm allow it (checked at construction); can be set to False
        (and back) to compare with the scalar calls.
        """
        return bool(self._vexp)

    @vector_tanh.setter
    def vector_tanh(self, value):
        self._vexp = vexp_usable() if value else 0

    @property
    def vector_dense(self):
        """Whether the fused network's sums run on FMA lanes (4 robots per pass on AVX-512F,
        2 on AVX2 + FMA; checked at construction), else scalar C99 ``fma`` calls.

        Bit-identical either way; can be set to False (and back) to compare.
        """
        return bool(self._dense)

    @vector_dense.setter
    def vector_dense(self, value):
        self._dense = dense_lanes() if value else 0

    @property
    def vector_sensing(self):
        """Whether the world's kernels run on lanes (bit-identical either way).

        The corrected mode's camera trigonometry and the headings' sin/cos on 4 lanes
        (AVX2); the camera candidates' gathering and the robots' overlap test on 8 lanes
        (AVX-512F); on where this CPU has them (checked at construction); can be set to
        False (and back) to compare with the scalar kernels.
        """
        return bool(self.w.vec or self.w.wide)

    @vector_sensing.setter
    def vector_sensing(self, value):
        self.w.vec = avx2_usable() if value else 0
        self.w.wide = avx512_usable() if value else 0
        self.w.rc.vec = self.w.vec

    @property
    def step_count(self):
        return self.w.step

    @property
    def poses(self):
        """(nrobots, 3): x, y (mm) and heading (radians, counter-clockwise from +x)."""
        return np.stack([self._buf["x"], self._buf["y"], self._buf["th"]], axis=1)

    @property
    def leds(self):
        """(nrobots, 2) booleans: red front LED, blue rear LED."""
        return np.stack([self._buf["red"], self._buf["blue"]], axis=1).astype(bool)

    @property
    def nest(self):
        """(x, y, radius) of the nest, mm."""
        return (self.w.nest_x, self.w.nest_y, self.w.nest_r)

    @property
    def in_nest(self):
        return self._buf["in_nest"].astype(bool)

    @property
    def battery(self):
        """Battery levels (foraging): in [0, 1] (corrected), or the reference's stored energy
        (1 after a recharge, 0.01 less per step, negative once empty)."""
        if self.w.reference:
            return self._buf["energy"].copy()
        return self._buf["battery"] / float(BATTERY_FULL)

    @property
    def carried(self):
        return self._buf["carried"].copy()

    @property
    def delivered(self):
        """Items each robot delivered to the nest in this episode (foraging)."""
        return self._buf["delivered"].copy()

    @property
    def food(self):
        """(20, 20) booleans indexed [row y, column x]: cells still holding their item."""
        return self._buf["food"].reshape(FOOD_GRID, FOOD_GRID).astype(bool)

    def set_poses(self, poses):
        """Place the robots by hand: (nrobots, 3) x, y, heading (no collision check)."""
        p = np.asarray(poses, dtype=np.float64)
        if p.shape != (self.nrobots, 3):
            raise ValueError(f"poses must have shape ({self.nrobots}, 3)")
        self._buf["x"][:] = p[:, 0]
        self._buf["y"][:] = p[:, 1]
        self._buf["th"][:] = np.mod(p[:, 2], 2 * np.pi)
        refresh_trig(&self.w)           # the cached cos/sin of the headings, used by step

    def set_leds(self, red, blue):
        self._buf["red"][:] = np.asarray(red, dtype=bool)
        self._buf["blue"][:] = np.asarray(blue, dtype=bool)

    def set_nest(self, x, y, radius=None):
        self.w.nest_x = x
        self.w.nest_y = y
        if radius is not None:
            self.w.nest_r = radius

    def set_battery(self, levels):
        """Battery levels: in [0, 1], rounded to steps of 0.01 (corrected); the energy as
        given (reference)."""
        if self.w.reference:
            self._buf["energy"][:] = np.asarray(levels, dtype=np.float64)
            return
        lv = np.clip(np.asarray(levels, dtype=np.float64), 0, 1)
        self._buf["battery"][:] = np.rint(lv * BATTERY_FULL).astype(np.intc)

    def set_carried(self, counts):
        self._buf["carried"][:] = np.asarray(counts, dtype=np.intc)

    def ir_lookup(self, str kind, gaps, bearings):
        """The table entry of one ``kind`` ("wall" or "robot") object per entry at ``gaps``
        (mm, surface gap) and ``bearings`` (radians from the heading), for tests: (n, 8),
        the entry the simulator adds for that object (zero out of range; not clipped)."""
        if kind not in ("wall", "robot"):
            raise ValueError(f"kind must be 'wall' or 'robot', got {kind!r}")
        cdef cnp.ndarray g = flat64(gaps)
        cdef cnp.ndarray bb = flat64(bearings)
        if g.shape[0] != bb.shape[0]:
            raise ValueError("gaps and bearings must have the same size")
        out = np.zeros((g.shape[0], IR_UNITS))
        cdef bint robot = kind == "robot"
        cdef Py_ssize_t k
        cdef double* po = dptr(out)
        for k in range(g.shape[0]):
            if robot:
                if g[k] < 100.0:
                    ir_add_double(ir_entry(self.w.ir.robot, ir_robot_row(g[k]),
                                           ir_bin_any(bb[k])), self.w.ir.robot_values,
                                  po + IR_UNITS * k)
            elif g[k] + ROBOT_RADIUS < 189.0:
                ir_add_double(ir_entry(self.w.ir.wall, ir_wall_row(g[k]), ir_bin_any(bb[k])),
                              self.w.ir.wall_values, po + IR_UNITS * k)
        return out

    def aggregation_fitness(self):
        """Eq. 6-7 for the current positions, averaged over robots (the reference's sums in
        its order in the reference mode; its in-nest flags are those of the last sensing)."""
        if self.w.reference:
            return ref_aggregation_fitness(&self.w)
        return aggregation_fitness(&self.w)

    def start(self, poses, nest, actions=None):
        """Start an episode from an imposed state (as the reference traces were replayed):
        the nest centre ``nest`` = (x, y) or (x, y, radius), the robots' ``poses`` (nrobots,
        3), the action buffer ``actions`` (nrobots, 4; zeros by default, as after a reset)
        from which the first observation's LEDs are taken; batteries full, an item in every
        cell, step 0.  Returns the first observation."""
        nest = np.asarray(nest, dtype=np.float64).ravel()
        if nest.size not in (2, 3):
            raise ValueError("nest must be (x, y) or (x, y, radius)")
        self.set_poses(poses)
        self.set_nest(nest[0], nest[1], nest[2] if nest.size == 3 else None)
        a = np.zeros((self.nrobots, NOUTPUTS)) if actions is None else np.asarray(
            actions, dtype=np.float64)
        if a.shape != (self.nrobots, NOUTPUTS):
            raise ValueError(f"actions must have shape ({self.nrobots}, {NOUTPUTS})")
        if self.w.reference:
            a = a.astype(np.float32).astype(np.float64)
        self._buf["act"][:] = a.ravel()
        episode_start(&self.w)
        return self.observation

    @property
    def camera_counts(self):
        """Reference camera, since construction: (targets seen, targets that could change an
        output and were evaluated, pairs whose exact angles were computed anew)."""
        return int(self.w.rc.n_targets), int(self.w.rc.n_kept), int(self.w.rc.n_exact)

    @property
    def camera_reused(self):
        """Reference camera, since construction: observers whose camera inputs were kept
        from the previous sensing (nothing within its range changed)."""
        return int(self.w.rc.n_reused)

    @property
    def sensing_reuse(self):
        """Reference mode: whether a robot's IR and camera inputs are kept from the previous
        sensing when nothing within their reach changed, and (more than 16 robots) its camera
        targets sorted starting from their previous order (the same values; off: always
        computed afresh, for the tests that compare both)."""
        return bool(self.w.rc.reuse)

    @sensing_reuse.setter
    def sensing_reuse(self, value):
        self.w.rc.reuse = 1 if value else 0

    # ------------------------------------------------------------------ fused evaluation
    def evaluate(self, params, seeds, int architecture=2, int nhiddens=10, int nlayers=1,
                 int bias=1, int afunction=2, int out_type=2, int heterogeneous=0):
        """Run one episode per seed with the network in C; return (fitness per episode, steps).

        ``params`` follows :mod:`evorobotpy3.net`'s layout for architecture 0 (feed-forward,
        ``nlayers`` hidden layers of ``nhiddens``) or 2 (fully recurrent); one set shared by
        all robots, or one per robot when ``heterogeneous``.  An episode runs ``maxsteps``
        steps (foraging: fewer if every battery is empty); its fitness is its summed reward.
        """
        cdef Net net
        keep = self._net_setup(&net, params, architecture, nhiddens, nlayers, bias, afunction,
                               out_type, heterogeneous)
        seeds_arr = np.asarray([int(s) & 0xFFFFFFFFFFFFFFFF for s in seeds], dtype=np.uint64)
        cdef int neps = seeds_arr.shape[0]
        fit = np.zeros(neps)
        cdef World* w = &self.w
        cdef double* actions = dptr(self._actions)
        cdef double* fitp = dptr(fit)
        cdef uint64_t* sp = <uint64_t*>cnp.PyArray_DATA(seeds_arr)
        cdef long long steps = 0
        cdef int e, t, bad = 0
        cdef double reward, total
        cdef bint done
        with nogil:
            for e in range(neps):
                if world_reset(w, sp[e]) != 0:
                    bad = 1
                    break
                net_reset(&net)
                total = 0.0
                for t in range(w.maxsteps):
                    net_step(&net, w.obs, w.ninputs, actions)
                    done = world_step(w, actions, &reward)
                    total += reward
                    steps += 1
                    if done:
                        break
                fitp[e] = total
        if bad:
            raise RuntimeError(f"cannot place {self.nrobots} robots in this arena")
        return fit, int(steps)


    cdef object _net_setup(self, Net* net, params, int architecture, int nhiddens, int nlayers,
                           int bias, int afunction, int out_type, int heterogeneous):
        """Fill ``net`` for ``params`` (the layout of :mod:`evorobotpy3.net`); return the
        arrays it points into (keep them alive while it runs)."""
        layout = net_layout(self.ninputs, NOUTPUTS, architecture, nhiddens, nlayers, bias)
        nsets = self.nrobots if heterogeneous else 1
        p = flat64(params)
        per_set = layout["nparams"]
        if p.size != per_set * nsets:
            raise ValueError(f"the network needs {per_set * nsets} parameters, got {p.size}")
        if afunction not in (1, 2, 3, 4) or out_type not in (1, 2, 3, 4):
            raise ValueError("afunction and out_type must be 1, 2, 3 or 4")
        bias_t, wt_t = transpose_params(p.reshape(nsets, per_set), layout)
        nneurons = layout["nneurons"]
        act = np.zeros((self.nrobots, nneurons))
        netin = np.zeros(self.nrobots * max(nneurons, 16) + 16)
        net.arch = architecture
        net.ni = self.ninputs
        net.nh = layout["nh"]
        net.nlayers = layout["nlayers"]
        net.no = NOUTPUTS
        net.afun = afunction
        net.ofun = out_type
        net.nrobots = self.nrobots
        net.nneurons = nneurons
        net.nsets = nsets
        net.set_bias = bias_t.shape[1]
        net.set_weights = wt_t.shape[1]
        net.stride_rec = padded(nneurons - self.ninputs)
        net.stride_h = padded(layout["nh"])
        net.stride_o = padded(NOUTPUTS)
        net.bias = dptr(bias_t)
        net.wt = dptr(wt_t)
        net.act = dptr(act)
        net.netin = dptr(netin)
        net.vexp = self._vexp
        net.dense = self._dense
        return bias_t, wt_t, act, netin

    def record(self, int steps, actions=None, params=None, int architecture=2, int nhiddens=10,
               int nlayers=1, int bias=1, int afunction=2, int out_type=2, int heterogeneous=0):
        """Run ``steps`` steps from the current state (after :meth:`reset` or :meth:`start`),
        also past a foraging episode's end, and record them: open loop with ``actions``
        (steps, nrobots, 4), or closed loop with the fused network of ``params`` (its state
        reset first; the network keywords as in :meth:`evaluate`).  Returns arrays indexed
        by step: ``actions`` (as the world used them: single precision in the reference
        mode), ``poses`` (nrobots, 3), ``obs`` (nrobots, ninputs), ``reward``, ``done``, and
        ``battery``, ``carried`` (nrobots) and ``items`` (on the ground) for foraging."""
        cdef Net net
        cdef bint closed = params is not None
        if closed == (actions is not None):
            raise ValueError("give either actions (open loop) or params (closed loop)")
        cdef int n = self.nrobots, ni = self.ninputs, m = n * NOUTPUTS
        if closed:
            keep = self._net_setup(&net, params, architecture, nhiddens, nlayers, bias,
                                   afunction, out_type, heterogeneous)
            given = np.zeros(1)
        else:
            given = np.ascontiguousarray(actions, dtype=np.float64)
            if given.shape != (steps, n, NOUTPUTS):
                raise ValueError(f"actions must have shape ({steps}, {n}, {NOUTPUTS})")
        rec = {"actions": np.zeros((steps, n, NOUTPUTS)), "poses": np.zeros((steps, n, 3)),
               "obs": np.zeros((steps, n, ni)), "reward": np.zeros(steps),
               "done": np.zeros(steps, dtype=np.uint8), "battery": np.zeros((steps, n)),
               "carried": np.zeros((steps, n), dtype=np.intc),
               "items": np.zeros(steps, dtype=np.intc)}
        cdef World* w = &self.w
        cdef double* buf = dptr(self._actions)
        cdef double* pg = dptr(given)
        cdef double* pa = dptr(rec["actions"])
        cdef double* pp = dptr(rec["poses"])
        cdef double* po = dptr(rec["obs"])
        cdef double* pr = dptr(rec["reward"])
        cdef double* pb = dptr(rec["battery"])
        cdef unsigned char* pd = <unsigned char*>cnp.PyArray_DATA(rec["done"])
        cdef int* pc = <int*>cnp.PyArray_DATA(rec["carried"])
        cdef int* pi = <int*>cnp.PyArray_DATA(rec["items"])
        cdef int t, k, items
        cdef double reward
        with nogil:
            if closed:
                net_reset(&net)
            for t in range(steps):
                if closed:
                    net_step(&net, w.obs, ni, buf)
                else:
                    for k in range(m):
                        buf[k] = pg[t * m + k]
                pd[t] = world_step(w, buf, &reward)
                pr[t] = reward
                for k in range(m):
                    pa[t * m + k] = w.act[k]
                for k in range(n * ni):
                    po[t * n * ni + k] = w.obs[k]
                items = 0
                for k in range(FOOD_GRID * FOOD_GRID):
                    items += w.food[k]
                pi[t] = items
                for k in range(n):
                    pp[(t * n + k) * 3] = w.x[k]
                    pp[(t * n + k) * 3 + 1] = w.y[k]
                    pp[(t * n + k) * 3 + 2] = w.th[k]
                    pc[t * n + k] = w.carried[k]
                    pb[t * n + k] = w.energy[k] if w.reference else (
                        w.battery[k] / <double>BATTERY_FULL)
        rec["done"] = rec["done"].astype(bool)
        if self.task != "foraging":
            for key in ("battery", "carried", "items"):
                del rec[key]
        return rec

def net_layout(int ninputs, int noutputs, int architecture, int nhiddens, int nlayers, int bias):
    """Sizes of a network the C path runs: blocks as (npost, npre), bias count, nparams."""
    if architecture == NET_FULLY_RECURRENT:
        if nhiddens < 0:
            raise ValueError("nhiddens must be >= 0")
        nrec = nhiddens + noutputs
        nneurons = ninputs + nrec
        blocks = [(nrec, nneurons)]
        nh, nl = nhiddens, 1
    elif architecture == NET_FEEDFORWARD:
        nl = nlayers if nhiddens > 0 else 0
        if nhiddens > 0 and nlayers < 1:
            raise ValueError("nlayers must be >= 1")
        nh = nhiddens
        sizes = [ninputs] + [nhiddens] * nl + [noutputs]
        blocks = [(sizes[k + 1], sizes[k]) for k in range(len(sizes) - 1)]
        nneurons = ninputs + nh * nl + noutputs
    else:
        raise ValueError("the C controller supports architecture 0 (feed-forward) and "
                         "2 (fully recurrent)")
    nbias = (nneurons - ninputs) if bias else 0
    nparams = nbias + sum(a * b for a, b in blocks)
    return {"blocks": blocks, "nbias": nbias, "ninputs": ninputs, "nparams": nparams, "nneurons": nneurons,
            "nh": nh, "nlayers": nl}


def padded(int width):
    """Row length of a transposed block: 16 (the register kernel) for up to 16 receivers."""
    return 16 if width <= 16 else width


def transpose_params(sets, layout):
    """Split parameter sets into bias tables (zeros without biases) and transposed blocks.

    Block (npost, npre) becomes npre rows of ``padded(npost)`` values (zero padding).
    """
    nsets = sets.shape[0]
    bias_t = np.zeros((nsets, layout["nneurons"] - layout["ninputs"]))
    size = sum(npre * padded(npost) for npost, npre in layout["blocks"])
    wt_t = np.zeros((nsets, size))
    for s in range(nsets):
        row = sets[s]
        if layout["nbias"]:
            bias_t[s, :layout["nbias"]] = row[:layout["nbias"]]
        off = layout["nbias"]
        out = 0
        for npost, npre in layout["blocks"]:
            block = row[off:off + npost * npre].reshape(npost, npre)
            table = np.zeros((npre, padded(npost)))
            table[:, :npost] = block.T
            wt_t[s, out:out + table.size] = table.ravel()
            off += npost * npre
            out += table.size
    return np.ascontiguousarray(bias_t), aligned_copy(wt_t)


def aligned_copy(a, int alignment=64):
    """A C-contiguous copy of ``a`` starting on an ``alignment``-byte boundary (a cache line:
    the 16-column weight rows are then loaded without crossing lines)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    raw = np.empty(a.size + alignment // 8, dtype=np.float64)
    skip = (-raw.ctypes.data % alignment) // 8
    out = raw[skip:skip + a.size].reshape(a.shape)
    out[...] = a
    return out


def tanh_blocks(t, bint lanes, int width=8):
    """The network's tanh over an array: on lanes (``lanes``, if usable here; at most
    ``width`` = 4 or 8 of them) or scalar."""
    cdef cnp.ndarray tt = flat64(t)
    out = np.empty(tt.shape[0])
    cdef int use = vexp_usable() if lanes else 0
    if use > width:
        use = 4
    cdef Py_ssize_t k, m
    cdef double* pt = dptr(tt)
    cdef double* po = dptr(out)
    for k in range(0, tt.shape[0], 16):
        m = min(16, tt.shape[0] - k)
        tanh_rows(pt + k, 0, po + k, 0, m, 1, use)
    return out


def exp_table():
    """The (256,) uint64 table of the 4-lane exp (fastmath.pxd), for tests."""
    out = np.empty(256, dtype=np.uint64)
    cdef uint64_t* po = <uint64_t*>cnp.PyArray_DATA(out)
    cdef int k
    for k in range(256):
        po[k] = exp_tab_entry(k)
    return out


def fast_math(y, x, t):
    """The C kernels on arrays, for tests: (fast_atan2(y, x), fast_asin(clip(x, 0, 1)), tanh(t))."""
    cdef cnp.ndarray yy = flat64(y)
    cdef cnp.ndarray xx = flat64(x)
    cdef cnp.ndarray tt = flat64(t)
    if yy.shape[0] != xx.shape[0]:
        raise ValueError("y and x must have the same size")
    out_atan = np.empty(yy.shape[0])
    out_asin = np.empty(yy.shape[0])
    out_tanh = np.empty(tt.shape[0])
    cdef double* py = dptr(yy)
    cdef double* px = dptr(xx)
    cdef double* pt = dptr(tt)
    cdef double* oa = dptr(out_atan)
    cdef double* os = dptr(out_asin)
    cdef double* ot = dptr(out_tanh)
    cdef Py_ssize_t k
    cdef double s
    for k in range(yy.shape[0]):
        oa[k] = fast_atan2(py[k], px[k])
        s = min(max(px[k], 0.0), 1.0)
        os[k] = fast_asin(s)
    for k in range(tt.shape[0]):
        ot[k] = net_activate(pt[k], 2)
    return out_atan, out_asin, out_tanh


def camera_trig(lx, ly, d, bearing, fx, fy, bint lanes):
    """The camera's per-candidate trigonometry (camera.pxd ``cam_trig``) on arrays, for tests.

    Returns (s, beta, alpha, ux, uy, cpsi, split); ``split`` is NaN where it is not needed
    (the boundary point is not on the visible arc).  ``lanes``: 4 lanes if usable here.
    """
    arrs = [flat64(a) for a in (lx, ly, d, bearing, fx, fy)]
    cdef Py_ssize_t n = arrs[0].shape[0]
    if any(a.shape[0] != n for a in arrs):
        raise ValueError("the arrays must have the same size")
    outs = [np.zeros(n) for _ in range(6)] + [np.full(n, np.nan)]
    cam_trig(<int>n, dptr(arrs[0]), dptr(arrs[1]), dptr(arrs[2]), dptr(arrs[3]), dptr(arrs[4]),
             dptr(arrs[5]), ROBOT_RADIUS, dptr(outs[0]), dptr(outs[1]), dptr(outs[2]),
             dptr(outs[3]), dptr(outs[4]), dptr(outs[5]), dptr(outs[6]),
             avx2_usable() if lanes else 0)
    s_, _, _, ux, uy, _, split = outs
    perp = -arrs[5] * ux + arrs[4] * uy
    split[~(np.abs(perp) > s_)] = np.nan
    return tuple(outs)


def sin_cos(x, bint lanes):
    """The headings' sin and cos (sincos.pxd ``sincos_n``) on an array, for tests: (sin, cos).

    ``lanes``: 4 lanes if usable here, else the scalar kernel.
    """
    cdef cnp.ndarray xx = flat64(x)
    out_s = np.empty(xx.shape[0])
    out_c = np.empty(xx.shape[0])
    sincos_n(<int>xx.shape[0], dptr(xx), dptr(out_s), dptr(out_c), avx2_usable() if lanes else 0)
    return out_s, out_c


def dense_lane_widths():
    """The lane widths of the network's dense sums this CPU runs (8: AVX-512F, 4: AVX2 +
    FMA), for tests; empty when only the scalar path exists."""
    widths = []
    if dense_lanes() == 8:
        widths.append(8)
    if avx2_fma_usable():
        widths.append(4)
    return tuple(widths)


def dense_sums(wt, long ws, src, int ss, int npre, int npost, int os, bias, int bs, int nb,
               int nrows, int lanes):
    """The network's dense sums (fastmath.pxd ``dense_rows``) on arrays, for tests.

    Row r reads weights ``wt[r*ws:]`` (npre x npost), sources ``src[r*ss:]``, biases
    ``bias[r*bs:]`` (the first ``nb`` columns) and fills ``out[r*os:][:npost]`` (the rest of
    ``out`` stays NaN); ``lanes``: 8, 4 or 0 (scalar).  Returns ``out``.
    """
    cdef cnp.ndarray w = flat64(wt)
    cdef cnp.ndarray sv = flat64(src)
    cdef cnp.ndarray bv = flat64(bias)
    if nrows < 1 or npre < 1 or npost < 1 or os < npost or ss < npre or nb > npost:
        raise ValueError("inconsistent sizes")
    if (w.shape[0] < (nrows - 1) * ws + npre * npost or sv.shape[0] < (nrows - 1) * ss + npre
            or bv.shape[0] < (nrows - 1) * bs + nb):
        raise ValueError("an array is too short for these sizes")
    if lanes not in (0, 4, 8) or (lanes and lanes not in dense_lane_widths()):
        raise ValueError(f"lanes {lanes} is not usable here")
    out = np.full(nrows * os, np.nan)
    dense_rows(dptr(w), ws, dptr(sv), ss, npre, npost, dptr(out), os, dptr(bv), bs, nb, nrows,
               lanes)
    return out


def min_max(x, y):
    """The camera's inline fmax and fmin (camera.pxd) on arrays, for tests: (fmax, fmin)."""
    cdef cnp.ndarray xx = flat64(x)
    cdef cnp.ndarray yy = flat64(y)
    if yy.shape[0] != xx.shape[0]:
        raise ValueError("x and y must have the same size")
    out_max = np.empty(xx.shape[0])
    out_min = np.empty(xx.shape[0])
    cdef double* px = dptr(xx)
    cdef double* py = dptr(yy)
    cdef double* omax = dptr(out_max)
    cdef double* omin = dptr(out_min)
    cdef Py_ssize_t k
    for k in range(xx.shape[0]):
        omax[k] = xd_fmax(px[k], py[k])
        omin[k] = xd_fmin(px[k], py[k])
    return out_max, out_min
