# cython: language_level=3
"""Infrared units: interpolation in the lookup tables built by :mod:`xdisc.irmodel`.

The response of unit ``u`` to one object at surface gap ``g`` and bearing ``b`` (relative to
the heading) is ``A(g + h_u(b))``; both factors are tables, interpolated linearly (1 degree,
0.25 mm).  Header-only: compiled into the simulator's extension.
"""

from libc.math cimport M_PI, floor

cdef enum:
    IR_UNITS = 8


cdef struct IRTables:
    const double* h_wall     # (361, 8) offset penalty (mm) per bearing degree and unit
    const double* h_robot
    const double* a_wall     # (n_gap,) response per gap; last entry 0
    const double* a_robot
    int n_gap
    double inv_gap_step              # table entries per mm
    double wall_range        # mm of gap beyond which walls are not sensed
    double robot_range       # mm of gap beyond which robots are not sensed


cdef inline double ir_gap_lookup(const double* a, int n, double step, double g) noexcept nogil:
    """Linear interpolation in a distance table (``step`` = entries per mm); 0 past its end."""
    if g <= 0.0:
        return a[0]
    cdef double pos = g * step
    if pos >= n - 1:
        return 0.0
    cdef int i = <int>pos
    cdef double f = pos - i
    return a[i] * (1.0 - f) + a[i + 1] * f


cdef inline void ir_accumulate(const IRTables* t, bint robot, double gap, double bearing,
                               double* acc) noexcept nogil:
    """Add one object's response to the 8 accumulators ``acc`` (bearing in radians)."""
    cdef double deg = bearing * (180.0 / M_PI)
    if deg < 0.0:                      # bearings arrive within a few turns of [0, 360)
        deg += 360.0
        if deg < 0.0:
            deg += 360.0
    elif deg >= 360.0:
        deg -= 360.0
    if deg < 0.0 or deg >= 360.0:
        deg = deg - 360.0 * floor(deg / 360.0)
    cdef int i = <int>deg
    if i >= 360:
        i = 359
    if i < 0:
        i = 0
    cdef double f = deg - i
    cdef const double* h = t.h_robot if robot else t.h_wall
    cdef const double* a = t.a_robot if robot else t.a_wall
    cdef const double* h0 = h + i * IR_UNITS
    cdef const double* h1 = h0 + IR_UNITS
    cdef int u
    cdef double end = (t.n_gap - 1) / t.inv_gap_step - gap    # penalties beyond: response 0
    for u in range(IR_UNITS):
        if h0[u] >= end and h1[u] >= end:
            continue
        acc[u] += ir_gap_lookup(a, t.n_gap, t.inv_gap_step, gap + h0[u] * (1.0 - f) + h1[u] * f)
