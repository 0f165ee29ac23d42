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

from xdisc.fastmath cimport avx2_usable  # noqa: F401  (the C kernels of cam_trig)

cdef extern from *:
    """
    #include <math.h>
    /* fmax/fmin as libm computes them on x86-64 (maxsd/minsd for ordered operands; with
       one NaN operand the other one, with two a NaN), inline and without branches */
    static inline double xd_fmax(double x, double y) {
        const double m = x > y ? x : y;
        return y != y ? x : m;
    }
    static inline double xd_fmin(double x, double y) {
        const double m = x < y ? x : y;
        return y != y ? x : m;
    }
    /* w if w > 0, else +0.0 (NaN too): maxsd's semantics, no branch */
    static inline double xd_pos_part(double w) { return w > 0.0 ? w : 0.0; }
    /* cam_in_view without branches: centre inside the cone, or within radius of the
       nearer boundary ray (along it) or of the apex (behind it) */
    static inline int xd_cam_in_view(double lx, double ly, double d2, double radius,
                                     double cos_half, double sin_half) {
        const double aly = fabs(ly);
        const double along = lx * cos_half + aly * sin_half;
        const double across = aly * cos_half - lx * sin_half;
        const int ahead = along >= 0.0;
        /* sqrt(d2) < radius, the square root only when d2 < (2 radius)^2 (overlapping
           robots): beyond, sqrt(d2) >= 2 radius exactly */
        const int apex = d2 < 4.0 * radius * radius && sqrt(d2) < radius;
        return (lx * sin_half >= aly * cos_half) | (ahead & (across < radius))
               | ((!ahead) & apex);
    }
    /* The trigonometry of camera candidates k < n, as cam_robot uses it: s = min(R/d, 1),
       beta (from the known bearing, wrapped to [-pi, pi], when below 1e8, else atan2),
       alpha = asin(s), (ux, uy) = -(lx, ly)/d, cpsi = sqrt(1 - s^2), split = bearing of
       the front/rear boundary point towards us (left unset by the lanes when no candidate
       of the 4 needs it).  The 4-lane version repeats the scalar operations lane by lane
       (IEEE operations, no FMA; selections instead of branches), so it is bit-identical;
       it is used when vec (xd_avx2_usable). */
    static inline void xd_cam_trig1(double lx, double ly, double d, double bearing, double fx,
                                    double fy, double radius, double *s_, double *beta,
                                    double *alpha, double *ux_, double *uy_, double *cpsi,
                                    double *split) {
        double s = radius / d;
        if (s > 1.0) s = 1.0;
        *s_ = s;
        *beta = bearing < 1e8 ? bearing - 2.0 * M_PI * floor(bearing / (2.0 * M_PI) + 0.5)
                              : xd_fast_atan2(ly, lx);
        *alpha = xd_fast_asin(s);
        const double ux = -lx / d, uy = -ly / d;
        *ux_ = ux;
        *uy_ = uy;
        *cpsi = sqrt(1.0 - s * s);
        const double perp = -fy * ux + fx * uy;
        if (fabs(perp) > s) {
            const double sign = perp > 0.0 ? 1.0 : -1.0;
            *split = xd_fast_atan2(ly + sign * radius * fx, lx - sign * radius * fy);
        }
    }
    #if XD_VTRIG
    __attribute__((target("avx2")))
    static void xd_cam_trig4(const double *lx_, const double *ly_, const double *d_,
                             const double *b_, const double *fx_, const double *fy_,
                             double radius, double *s_, double *beta_, double *alpha_,
                             double *ux_, double *uy_, double *cpsi_, double *split_) {
        const __m256d absm = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
        const __m256d sgn = _mm256_castsi256_pd(_mm256_set1_epi64x((long long)0x8000000000000000ULL));
        const __m256d one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd();
        const __m256d R = _mm256_set1_pd(radius), twopi = _mm256_set1_pd(2.0 * M_PI);
        const __m256d lx = _mm256_loadu_pd(lx_), ly = _mm256_loadu_pd(ly_);
        const __m256d d = _mm256_loadu_pd(d_), b = _mm256_loadu_pd(b_);
        const __m256d fx = _mm256_loadu_pd(fx_), fy = _mm256_loadu_pd(fy_);
        __m256d s = _mm256_div_pd(R, d);
        s = _mm256_blendv_pd(s, one, _mm256_cmp_pd(s, one, _CMP_GT_OQ));
        _mm256_storeu_pd(s_, s);
        const __m256d known = _mm256_cmp_pd(b, _mm256_set1_pd(1e8), _CMP_LT_OQ);
        __m256d beta = _mm256_sub_pd(b, _mm256_mul_pd(twopi, _mm256_floor_pd(
            _mm256_add_pd(_mm256_div_pd(b, twopi), _mm256_set1_pd(0.5)))));
        if (_mm256_movemask_pd(known) != 15)
            beta = _mm256_blendv_pd(xd_atan2_4(ly, lx), beta, known);
        _mm256_storeu_pd(beta_, beta);
        _mm256_storeu_pd(alpha_, xd_asin_4(s));
        const __m256d ux = _mm256_div_pd(_mm256_xor_pd(lx, sgn), d);
        const __m256d uy = _mm256_div_pd(_mm256_xor_pd(ly, sgn), d);
        _mm256_storeu_pd(ux_, ux);
        _mm256_storeu_pd(uy_, uy);
        _mm256_storeu_pd(cpsi_, _mm256_sqrt_pd(_mm256_sub_pd(one, _mm256_mul_pd(s, s))));
        const __m256d perp = _mm256_add_pd(_mm256_mul_pd(_mm256_xor_pd(fy, sgn), ux),
                                           _mm256_mul_pd(fx, uy));
        const __m256d need = _mm256_cmp_pd(_mm256_and_pd(perp, absm), s, _CMP_GT_OQ);
        if (_mm256_testz_pd(need, need)) return;
        const __m256d sr = _mm256_blendv_pd(_mm256_xor_pd(R, sgn), R,
                                            _mm256_cmp_pd(perp, zero, _CMP_GT_OQ));
        _mm256_storeu_pd(split_, xd_atan2_4(_mm256_add_pd(ly, _mm256_mul_pd(sr, fx)),
                                            _mm256_sub_pd(lx, _mm256_mul_pd(sr, fy))));
    }
    #endif
    static inline void xd_cam_trig(int n, const double *lx, const double *ly, const double *d,
                                   const double *b, const double *fx, const double *fy,
                                   double radius, double *s, double *beta, double *alpha,
                                   double *ux, double *uy, double *cpsi, double *split,
                                   int vec) {
        int k = 0;
    #if XD_VTRIG
        if (vec) {
            for (; k + 4 <= n; k += 4)
                xd_cam_trig4(lx + k, ly + k, d + k, b + k, fx + k, fy + k, radius, s + k,
                             beta + k, alpha + k, ux + k, uy + k, cpsi + k, split + k);
        }
    #endif
        for (; k < n; k++)
            xd_cam_trig1(lx[k], ly[k], d[k], b[k], fx[k], fy[k], radius, s + k, beta + k,
                         alpha + k, ux + k, uy + k, cpsi + k, split + k);
    }
    """
    double fmax "xd_fmax" (double x, double y) noexcept nogil
    double fmin "xd_fmin" (double x, double y) noexcept nogil
    double pos_part "xd_pos_part" (double w) noexcept nogil
    bint cam_in_view_c "xd_cam_in_view" (double lx, double ly, double d2, double radius,
                                          double cos_half, double sin_half) noexcept nogil
    void cam_trig "xd_cam_trig" (int n, const double* lx, const double* ly, const double* d,
                                 const double* b, const double* fx, const double* fy,
                                 double radius, double* s, double* beta, double* alpha,
                                 double* ux, double* uy, double* cpsi, double* split,
                                 int vec) noexcept nogil

cdef enum:
    CAM_S0_RED = 0
    CAM_S0_BLUE = 1
    CAM_S1_RED = 2
    CAM_S1_BLUE = 3


cdef inline void cam_emit(double x, double y, double half, double* right,
                          double* left) noexcept nogil:
    """Add the parts of the visible span [x, y] that fall in the right and left sectors.

    Without branches: a part that is empty adds +0.0, which leaves the sums (+0.0 plus
    positive widths, never -0.0) unchanged.
    """
    right[0] += pos_part(fmin(y, 0.0) - fmax(x, -half))
    left[0] += pos_part(fmin(y, half) - fmax(x, 0.0))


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
    cdef double* right = acc + (CAM_S0_RED if red else CAM_S0_BLUE)
    cam_visible(lo, hi, n, a, b, half, right, right + (CAM_S1_RED - CAM_S0_RED))


cdef inline bint cam_in_view(double lx, double ly, double d2, double radius, double cos_half,
                             double sin_half) noexcept nogil:
    """Whether a disc at (lx, ly) (camera frame, squared distance d2) meets the cone
    |bearing| <= half.

    False when its centre is outside the cone and farther than ``radius`` from the nearer
    boundary ray (or, behind the apex, from the apex): such a robot can neither be seen nor
    hide anything that can.  No trigonometry, no branches (``xd_cam_in_view``).
    """
    return cam_in_view_c(lx, ly, d2, radius, cos_half, sin_half)


cdef inline int cam_robot(double lx, double ly, double s, double beta, double alpha,
                          double ux, double uy, double cpsi, double split, double fx,
                          double fy, bint red_on, bint blue_on, double radius, double half,
                          double* lo, double* hi, int n, double* acc) noexcept nogil:
    """Perceive one robot at (lx, ly) in the camera's frame, heading (fx, fy).

    The trigonometry comes from ``cam_trig``: ``s`` = min(R/d, 1), bearing ``beta`` in
    (-pi, pi], half-width ``alpha`` = asin(s), unit vector (ux, uy) from it to us, ``cpsi`` =
    sqrt(1 - s^2), ``split`` = bearing of the front/rear boundary point towards us (used only
    when that point lies on the visible arc).  Adds its visible coloured widths (radians) to
    ``acc`` and its span to the occluders; returns the new occluder count.
    """
    if beta - alpha >= half or beta + alpha <= -half:
        return n
    cdef double lo_all = beta - alpha, hi_all = beta + alpha
    cdef double vis_lo = fmax(lo_all, -half), vis_hi = fmin(hi_all, half)
    cdef int k
    for k in range(n):                      # hidden entirely behind nearer robots: done
        if lo[k] <= vis_lo and vis_hi <= hi[k]:
            return n
    cdef double fa, fb, perp
    cdef bint front_low
    if red_on or blue_on:
        fa = ux * fx + uy * fy              # u . f: > 0 when it faces us
        fb = -uy * fx + ux * fy             # u_perp . f
        # the front/rear boundary points are p +- R f_perp, f_perp = (-fy, fx); the one
        # towards us lies on the visible arc when |f_perp . u| > R / d
        perp = -fy * ux + fx * uy
        if fabs(perp) > s:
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
