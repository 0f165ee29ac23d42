# cython: language_level=3
"""Infrared units: the model of :mod:`xdisc.irmodel` evaluated from its tables.

Unit ``u`` reads one object at surface gap ``g`` and bearing ``b`` (relative to the heading)
as ``max(0, amp_u(b) - slope_u(b) * max(g, floor))^2 * taper(g)``: ``amp`` and ``slope`` per
node of bearing (every 2 degrees), interpolated with the weight ``3t^2 - 2t^3``; ``taper``
per 2 mm of gap, interpolated linearly.  All 8 units share the node and the weight, so a
lookup reads two contiguous rows of the table and needs no branch per unit.  Header-only:
compiled into the simulator's extension.
"""

from libc.math cimport M_PI, floor

cdef enum:
    IR_UNITS = 8
    IR_NODES = 180          # nodes of bearing: a table has IR_NODES + 1 rows (the last = the first)
    IR_ROW = 16             # a row: the 8 units' amp, then their slope

cdef extern from *:
    """
    /* The 8 units of ir_accumulate on lanes: the scalar loop's operations (mul, mul, add;
       mul, sub; a selection for the max with 0; mul, mul, add) on GCC vectors, 8 wide for
       AVX-512F, twice 4 wide for AVX2, so bit-identical to the scalar loop on either.  A unit whose line is <= 0 (or NaN) adds +0.0, which leaves
       its accumulator unchanged (the sums start at +0.0 and add non-negative terms). */
    #if defined(__GNUC__) && defined(__x86_64__)
    #include <string.h>
    #define XD_VIR 1
    typedef double xd_ir_v8d __attribute__((vector_size(64)));
    typedef long long xd_ir_v8l __attribute__((vector_size(64)));
    typedef double xd_ir_v4d __attribute__((vector_size(32)));
    typedef long long xd_ir_v4l __attribute__((vector_size(32)));
    /* units k .. k + W - 1 on one W-wide vector (types VD, VL) */
    #define XD_IR_UNITS(NAME, TARGET, VD, VL, W) \
    __attribute__((target(TARGET))) \
    static void NAME(const double *row0, const double *row1, double r, double s, double g, \
                     double tau, double *acc) { \
        for (int k = 0; k < 8; k += W) { \
            VD a0, a1, b0, b1, sum; \
            memcpy(&a0, row0 + k, sizeof(VD)); memcpy(&b0, row0 + 8 + k, sizeof(VD)); \
            memcpy(&a1, row1 + k, sizeof(VD)); memcpy(&b1, row1 + 8 + k, sizeof(VD)); \
            memcpy(&sum, acc + k, sizeof(VD)); \
            const VD amp = a0 * r + a1 * s; \
            const VD slope = b0 * r + b1 * s; \
            VD x = amp - slope * g; \
            const VL lit = x > 0.0; \
            x = (VD)((VL)x & lit); \
            sum = sum + x * x * tau; \
            memcpy(acc + k, &sum, sizeof(VD)); \
        } \
    }
    XD_IR_UNITS(xd_ir_units8_avx512, "avx512f", xd_ir_v8d, xd_ir_v8l, 8)
    XD_IR_UNITS(xd_ir_units8_avx2, "avx2", xd_ir_v4d, xd_ir_v4l, 4)
    static void xd_ir_units8(int lanes, const double *row0, const double *row1, double r,
                             double s, double g, double tau, double *acc) {
        if (lanes == 8) xd_ir_units8_avx512(row0, row1, r, s, g, tau, acc);
        else xd_ir_units8_avx2(row0, row1, r, s, g, tau, acc);
    }
    #else
    #define XD_VIR 0
    static void xd_ir_units8(int lanes, const double *row0, const double *row1, double r,
                             double s, double g, double tau, double *acc) {}
    #endif
    """
    const int VIR "XD_VIR"
    void ir_units8 "xd_ir_units8" (int lanes, const double* row0, const double* row1,
                                   double r, double s, double g, double tau,
                                   double* acc) noexcept nogil


cdef struct IRTables:
    const double* lobe_wall      # (IR_NODES + 1, IR_ROW): amp and slope per node of bearing
    const double* lobe_robot
    const double* taper_wall     # per TAPER_STEP mm of gap from 0; past the end, the last
    const double* taper_robot
    int n_taper_wall
    int n_taper_robot
    double inv_taper_step        # taper entries per mm
    double nodes_per_deg
    double floor_wall            # mm: smaller gaps read as this one
    double floor_robot
    double wall_range            # mm of gap from which walls read 0
    double robot_range           # mm of gap from which robots read 0
    int lanes                    # the 8 units on lanes: 8 (AVX-512F), 4 (AVX2), 0 (scalar)


cdef inline double ir_taper(const double* t, int n, double step, double g) noexcept nogil:
    """Linear interpolation in a taper table (``step`` = entries per mm, g >= 0)."""
    cdef double pos = g * step
    if pos >= n - 1:
        return t[n - 1]
    cdef int i = <int>pos
    cdef double f = pos - i
    return t[i] * (1.0 - f) + t[i + 1] * f


cdef inline void ir_accumulate(const IRTables* t, bint robot, double gap, double bearing,
                               double* acc) noexcept nogil:
    """Add one object's response to the 8 accumulators ``acc`` (bearing in radians)."""
    cdef double deg = bearing * (180.0 / M_PI)
    # bearings arrive within a few turns of [0, 360): one turn added or taken by selections
    # (twice added below -360), not branches
    cdef double up = deg + 360.0, down = deg - 360.0
    cdef double up2 = up + 360.0
    up = up2 if up < 0.0 else up
    down = down if deg >= 360.0 else deg
    deg = up if deg < 0.0 else down
    if deg < 0.0 or deg >= 360.0:
        deg = deg - 360.0 * floor(deg / 360.0)
    cdef double pos = deg * t.nodes_per_deg
    cdef int i = <int>pos
    if i >= IR_NODES:
        i = IR_NODES - 1
    if i < 0:
        i = 0
    cdef double f = pos - i
    cdef double s = f * f * (3.0 - 2.0 * f)
    cdef double r = 1.0 - s
    cdef const double* row0
    cdef double g, tau
    if robot:
        row0 = t.lobe_robot + i * IR_ROW
        g = gap if gap > t.floor_robot else t.floor_robot
        tau = ir_taper(t.taper_robot, t.n_taper_robot, t.inv_taper_step, g)
    else:
        row0 = t.lobe_wall + i * IR_ROW
        g = gap if gap > t.floor_wall else t.floor_wall
        tau = ir_taper(t.taper_wall, t.n_taper_wall, t.inv_taper_step, g)
    cdef const double* row1 = row0 + IR_ROW
    if VIR and t.lanes:
        ir_units8(t.lanes, row0, row1, r, s, g, tau, acc)
        return
    cdef int u
    cdef double x
    for u in range(IR_UNITS):
        x = (row0[u] * r + row1[u] * s) - (row0[IR_UNITS + u] * r + row1[IR_UNITS + u] * s) * g
        x = x if x > 0.0 else 0.0
        acc[u] += x * x * tau
