# cython: language_level=3
"""The frontal linear camera: coloured angular spans of the other robots, nearest first.

A perceived robot is a disc of radius R whose front half carries the red LED and whose rear
half the blue one; a LED that is off shows black.  From the camera's centre the disc covers the
exact tangent span ``[beta - asin(R/d), beta + asin(R/d)]``; the front/rear boundary (the diameter
perpendicular to the perceived robot's heading) splits the visible rim arc at the bearing of
the boundary point that lies on that arc, if one does.  Robots are processed nearest first and
each span (black parts included) hides whatever lies behind it: the visible part of a span is
the span minus the union of nearer spans, so every direction is counted at most once.  The
field of view ``[-half, half]`` (relative to the heading, counter-clockwise positive) has two
sectors: 0 = right ``[-half, 0]``, 1 = left ``[0, half]``.  Header-only.
"""

from libc.math cimport M_PI, fabs, floor, sqrt

from xdisc.fastmath cimport fast_asin, fast_atan2

cdef extern from *:
    """
    #include <math.h>
    /* fmax/fmin as libm computes them on x86-64 (maxsd/minsd for ordered operands), inline;
       NaN operands go to libm */
    static inline double xd_fmax(double x, double y) {
        if (x != x || y != y) return fmax(x, y);
        return x > y ? x : y;
    }
    static inline double xd_fmin(double x, double y) {
        if (x != x || y != y) return fmin(x, y);
        return x < y ? x : y;
    }
    """
    double fmax "xd_fmax" (double x, double y) noexcept nogil
    double fmin "xd_fmin" (double x, double y) noexcept nogil

cdef enum:
    CAM_S0_RED = 0
    CAM_S0_BLUE = 1
    CAM_S1_RED = 2
    CAM_S1_BLUE = 3


cdef inline void cam_emit(double x, double y, double half, double* right,
                          double* left) noexcept nogil:
    """Add the parts of the visible span [x, y] that fall in the right and left sectors."""
    cdef double w = fmin(y, 0.0) - fmax(x, -half)
    if w > 0.0:
        right[0] += w
    w = fmin(y, half) - fmax(x, 0.0)
    if w > 0.0:
        left[0] += w


cdef inline void cam_visible(const double* lo, const double* hi, int n, double a, double b,
                             double half, double* right, double* left) noexcept nogil:
    """Emit [a, b] minus the union of the sorted disjoint occluders (lo[k], hi[k])."""
    cdef double cur = a
    cdef int k
    for k in range(n):
        if hi[k] <= cur:
            continue
        if lo[k] >= b:
            break
        if lo[k] > cur:
            cam_emit(cur, lo[k], half, right, left)
        cur = hi[k]
        if cur >= b:
            return
    if cur < b:
        cam_emit(cur, b, half, right, left)


cdef inline int cam_occlude(double* lo, double* hi, int n, double a, double b) noexcept nogil:
    """Insert [a, b] into the sorted disjoint occluder list, merging; return the new count."""
    cdef int k = 0
    while k < n and hi[k] < a:
        k += 1
    cdef int m = k
    cdef double na = a, nb = b
    while m < n and lo[m] <= b:
        if lo[m] < na:
            na = lo[m]
        if hi[m] > nb:
            nb = hi[m]
        m += 1
    cdef int removed = m - k, j
    if removed == 0:
        j = n
        while j > k:
            lo[j] = lo[j - 1]
            hi[j] = hi[j - 1]
            j -= 1
        lo[k] = na
        hi[k] = nb
        return n + 1
    lo[k] = na
    hi[k] = nb
    for j in range(m, n):
        lo[j - removed + 1] = lo[j]
        hi[j - removed + 1] = hi[j]
    return n - removed + 1


cdef inline void cam_span(const double* lo, const double* hi, int n, double a, double b,
                          double half, bint red, double* acc) noexcept nogil:
    """Account one coloured span of a perceived robot (after clipping to the field of view)."""
    a = fmax(a, -half)
    b = fmin(b, half)
    if b <= a:
        return
    if red:
        cam_visible(lo, hi, n, a, b, half, &acc[CAM_S0_RED], &acc[CAM_S1_RED])
    else:
        cam_visible(lo, hi, n, a, b, half, &acc[CAM_S0_BLUE], &acc[CAM_S1_BLUE])


cdef inline bint cam_in_view(double lx, double ly, double d, double radius, double cos_half,
                             double sin_half) noexcept nogil:
    """Whether a disc at (lx, ly) (camera frame, distance d) meets the cone |bearing| <= half.

    False when its centre is outside the cone and farther than ``radius`` from the nearer
    boundary ray (or, behind the apex, from the apex): such a robot can neither be seen nor
    hide anything that can.  No trigonometry.
    """
    cdef double aly = fabs(ly), along, across
    if lx * sin_half >= aly * cos_half:
        return True
    along = lx * cos_half + aly * sin_half
    across = aly * cos_half - lx * sin_half
    if along >= 0.0:
        return across < radius
    return d < radius


cdef inline int cam_robot(double lx, double ly, double d, double bearing, double fx,
                          double fy, bint red_on, bint blue_on, double radius, double half,
                          double* lo, double* hi, int n, double* acc) noexcept nogil:
    """Perceive one robot at (lx, ly) in the camera's frame, distance d, heading (fx, fy).

    ``bearing`` is its bearing relative to the heading if already known (any 2 pi offset),
    or a value above 1e8.  Adds its visible coloured widths (radians) to ``acc`` and its span
    to the occluders; returns the new occluder count.
    """
    cdef double s = radius / d
    if s > 1.0:
        s = 1.0
    cdef double beta
    if bearing < 1e8:
        beta = bearing - 2.0 * M_PI * floor(bearing / (2.0 * M_PI) + 0.5)
    else:
        beta = fast_atan2(ly, lx)
    cdef double alpha = fast_asin(s)
    if beta - alpha >= half or beta + alpha <= -half:
        return n
    cdef double lo_all = beta - alpha, hi_all = beta + alpha
    cdef double vis_lo = fmax(lo_all, -half), vis_hi = fmin(hi_all, half)
    cdef int k
    for k in range(n):                      # hidden entirely behind nearer robots: done
        if lo[k] <= vis_lo and vis_hi <= hi[k]:
            return n
    cdef double ux, uy, fa, fb, perp, sign, qx, qy, split, cpsi
    cdef bint front_low
    if red_on or blue_on:
        ux = -lx / d                        # unit vector from the perceived robot to us
        uy = -ly / d
        fa = ux * fx + uy * fy              # u . f: > 0 when it faces us
        fb = -uy * fx + ux * fy             # u_perp . f
        # the front/rear boundary points are p +- R f_perp, f_perp = (-fy, fx); the one
        # towards us lies on the visible arc when |f_perp . u| > R / d
        perp = -fy * ux + fx * uy
        cpsi = sqrt(1.0 - s * s)            # sin of the visible half-arc angle
        if fabs(perp) > s:
            sign = 1.0 if perp > 0.0 else -1.0
            qx = lx - sign * radius * fy
            qy = ly + sign * radius * fx
            split = fast_atan2(qy, qx)
            # the lower-bearing tangent point is the rim point at +psi_max from u
            front_low = s * fa + cpsi * fb > 0.0
            if (front_low and red_on) or (not front_low and blue_on):
                cam_span(lo, hi, n, lo_all, split, half, front_low, acc)
            if (not front_low and red_on) or (front_low and blue_on):
                cam_span(lo, hi, n, split, hi_all, half, not front_low, acc)
        else:
            if fa > 0.0:
                if red_on:
                    cam_span(lo, hi, n, lo_all, hi_all, half, True, acc)
            elif blue_on:
                cam_span(lo, hi, n, lo_all, hi_all, half, False, acc)
    return cam_occlude(lo, hi, n, vis_lo, vis_hi)
