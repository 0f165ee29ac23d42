# cython: language_level=3
"""Infrared units: interpolation in the lookup tables built by :mod:`xdisc.irmodel`.

The response of unit ``u`` to one object at surface gap ``g`` and bearing ``b`` (relative to
the heading) is ``A(g + h_u(b))``; both factors are tables, interpolated linearly (1 degree,
0.25 mm).  Header-only: compiled into the simulator's extension.
"""

from libc.math cimport M_PI, floor

cdef enum:
    IR_UNITS = 8

cdef extern from *:
    """
    #include <math.h>
    /* The 8 units' table lookups of ir_accumulate on 8 lanes (AVX-512F): the same
       operations per unit (mul, add, truncation to int, interpolation), selections instead
       of branches; a unit that the scalar code skips or finds beyond the table adds +0.0,
       which leaves its accumulator unchanged (the sums start at +0.0 and add non-negative
       table values, so they are never -0.0).  Bit-identical to the scalar loop. */
    #if defined(__GNUC__) && defined(__x86_64__)
    #include <immintrin.h>
    #define XD_VIR 1
    __attribute__((target("avx512f")))
    static void xd_ir_units8(const double *h0, const double *h1, const double *a, int n_gap,
                             double step, double gap, double f, double end, double *acc) {
        const __m512d H0 = _mm512_loadu_pd(h0), H1 = _mm512_loadu_pd(h1);
        const __m512d endv = _mm512_set1_pd(end), one = _mm512_set1_pd(1.0);
        const __mmask8 skip = _mm512_cmp_pd_mask(H0, endv, _CMP_GE_OQ)
                              & _mm512_cmp_pd_mask(H1, endv, _CMP_GE_OQ);
        const __m512d g = _mm512_add_pd(
            _mm512_add_pd(_mm512_set1_pd(gap), _mm512_mul_pd(H0, _mm512_set1_pd(1.0 - f))),
            _mm512_mul_pd(H1, _mm512_set1_pd(f)));
        const __mmask8 le0 = _mm512_cmp_pd_mask(g, _mm512_setzero_pd(), _CMP_LE_OQ);
        const __m512d pos = _mm512_mul_pd(g, _mm512_set1_pd(step));
        const __mmask8 inside = _mm512_cmp_pd_mask(pos, _mm512_set1_pd((double)(n_gap - 1)),
                                                   _CMP_LT_OQ);
        const __mmask8 interp = inside & (__mmask8)~le0 & (__mmask8)~skip;
        const __m256i i32 = _mm512_mask_cvttpd_epi32(_mm256_setzero_si256(), interp, pos);
        const __m512d fi = _mm512_sub_pd(pos, _mm512_cvtepi32_pd(i32));
        const __m512d a0 = _mm512_mask_i32gather_pd(_mm512_setzero_pd(), interp, i32, a, 8);
        const __m512d a1 = _mm512_mask_i32gather_pd(_mm512_setzero_pd(), interp, i32, a + 1, 8);
        __m512d v = _mm512_add_pd(_mm512_mul_pd(a0, _mm512_sub_pd(one, fi)),
                                  _mm512_mul_pd(a1, fi));
        v = _mm512_maskz_mov_pd(interp, v);
        v = _mm512_mask_mov_pd(v, le0 & (__mmask8)~skip, _mm512_set1_pd(a[0]));
        _mm512_storeu_pd(acc, _mm512_add_pd(_mm512_loadu_pd(acc), v));
    }
    #else
    #define XD_VIR 0
    static void xd_ir_units8(const double *h0, const double *h1, const double *a, int n_gap,
                             double step, double gap, double f, double end, double *acc) {}
    #endif
    """
    const int VIR "XD_VIR"
    void ir_units8 "xd_ir_units8" (const double* h0, const double* h1, const double* a,
                                   int n_gap, double step, double gap, double f, double end,
                                   double* acc) noexcept nogil


cdef struct IRTables:
    const double* h_wall     # (361, 8) offset penalty (mm) per bearing degree and unit
    const double* h_robot
    const double* a_wall     # (n_gap,) response per gap; last entry 0
    const double* a_robot
    int n_gap
    double inv_gap_step              # table entries per mm
    double wall_range        # mm of gap beyond which walls are not sensed
    double robot_range       # mm of gap beyond which robots are not sensed
    int wide                 # the 8 units on AVX-512 lanes (ir_units8)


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
    # bearings arrive within a few turns of [0, 360): one turn added or taken by selections
    # (twice added below -360), not branches
    cdef double up = deg + 360.0, down = deg - 360.0
    cdef double up2 = up + 360.0
    up = up2 if up < 0.0 else up
    down = down if deg >= 360.0 else deg
    deg = up if deg < 0.0 else down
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
    if VIR and t.wide:
        ir_units8(h0, h1, a, t.n_gap, t.inv_gap_step, gap, f, end, acc)
        return
    for u in range(IR_UNITS):
        if h0[u] >= end and h1[u] >= end:
            continue
        acc[u] += ir_gap_lookup(a, t.n_gap, t.inv_gap_step, gap + h0[u] * (1.0 - f) + h1[u] * f)
