# cython: language_level=3
"""sin and cos of the robots' headings: our own kernel, scalar and on 4 lanes (AVX2).

Why not libm: a step turns every robot, and libm's ``sincos`` was the largest single cost of
an aggregation step (about 12 %), one call per robot with unpredictable branches inside; the
headings of all robots are known before any collision test, so they can be computed on lanes.
Owning the function also makes the swarm independent of the libm version.

Method: ``k = floor(x 2/pi + 1/2)``, ``r = x - k pi/2`` with pi/2 split in three parts (the
first two of 33 significant bits, so ``k`` times them is exact for ``|k| < 2^20``), then the
Taylor series of sin (to r^17) and cos (to r^18) on ``|r| <= pi/4`` (truncation below 2^-62)
and the quadrant ``k mod 4``.  The 4-lane version repeats the scalar operations lane by lane
(IEEE mul/add/sub, no FMA, selections instead of branches), so both give the same bits;
``tests/test_xdisc_kernels.py`` checks that and the accuracy against numpy.  Arguments with
``|x| >= 2^20`` (never headings, which are kept in [0, 2 pi)), infinities and NaN go to libm.
Header-only.
"""

cdef extern from *:
    """
    #include <math.h>
    #define XD_SC_INV_PIO2 0x1.45f306dc9c883p-1      /* 2/pi */
    #define XD_SC_P1 0x1.921fb54400000p+0            /* pi/2 = P1 + P2 + P3 */
    #define XD_SC_P2 0x1.0b4611a600000p-34
    #define XD_SC_P3 0x1.3198a2e037073p-69
    #define XD_SC_LIMIT 0x1p20
    /* sin: r + r^3 (S3 + z (S5 + ...)), z = r^2; cos: 1 - z/2 + z^2 (C4 + z (C6 + ...)):
       the Taylor coefficients +-1/n!, each the double nearest to it */
    #define XD_S3 -0x1.5555555555555p-3
    #define XD_S5 0x1.1111111111111p-7
    #define XD_S7 -0x1.a01a01a01a01ap-13
    #define XD_S9 0x1.71de3a556c734p-19
    #define XD_S11 -0x1.ae64567f544e4p-26
    #define XD_S13 0x1.6124613a86d09p-33
    #define XD_S15 -0x1.ae7f3e733b81fp-41
    #define XD_S17 0x1.952c77030ad4ap-49
    #define XD_C4 0x1.5555555555555p-5
    #define XD_C6 -0x1.6c16c16c16c17p-10
    #define XD_C8 0x1.a01a01a01a01ap-16
    #define XD_C10 -0x1.27e4fb7789f5cp-22
    #define XD_C12 0x1.1eed8eff8d898p-29
    #define XD_C14 -0x1.93974a8c07c9dp-37
    #define XD_C16 0x1.ae7f3e733b81fp-45
    #define XD_C18 -0x1.6827863b97d97p-53
    static inline void xd_sincos1(double x, double *s_, double *c_) {
        if (!(fabs(x) < XD_SC_LIMIT)) { *s_ = sin(x); *c_ = cos(x); return; }
        const double k = floor(x * XD_SC_INV_PIO2 + 0.5);
        const double r = ((x - k * XD_SC_P1) - k * XD_SC_P2) - k * XD_SC_P3;
        const double z = r * r;
        double ps = XD_S17;
        ps = ps * z + XD_S15;
        ps = ps * z + XD_S13;
        ps = ps * z + XD_S11;
        ps = ps * z + XD_S9;
        ps = ps * z + XD_S7;
        ps = ps * z + XD_S5;
        ps = ps * z + XD_S3;
        double pc = XD_C18;
        pc = pc * z + XD_C16;
        pc = pc * z + XD_C14;
        pc = pc * z + XD_C12;
        pc = pc * z + XD_C10;
        pc = pc * z + XD_C8;
        pc = pc * z + XD_C6;
        pc = pc * z + XD_C4;
        const double sr = r + (r * z) * ps;
        const double cr = (1.0 - 0.5 * z) + (z * z) * pc;
        const double m = k - 4.0 * floor(k * 0.25);          /* k mod 4: 0, 1, 2 or 3 */
        const int odd = (m == 1.0) | (m == 3.0);
        const double sw = odd ? cr : sr, cw = odd ? sr : cr;
        *s_ = m >= 2.0 ? -sw : sw;
        *c_ = ((m == 1.0) | (m == 2.0)) ? -cw : cw;
    }
    #if defined(__GNUC__) && defined(__x86_64__)
    #include <immintrin.h>
    #define XD_VSINCOS 1
    __attribute__((target("avx2")))
    static void xd_sincos4(const double *x_, double *s_, double *c_) {
        const __m256d x = _mm256_loadu_pd(x_);
        const __m256d absm = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
        const __m256d sgn = _mm256_castsi256_pd(_mm256_set1_epi64x((long long)0x8000000000000000ULL));
        const __m256d inside = _mm256_cmp_pd(_mm256_and_pd(x, absm), _mm256_set1_pd(XD_SC_LIMIT),
                                             _CMP_LT_OQ);
        if (_mm256_movemask_pd(inside) != 15) {
            for (int j = 0; j < 4; j++) xd_sincos1(x_[j], s_ + j, c_ + j);
            return;
        }
        const __m256d k = _mm256_floor_pd(_mm256_add_pd(
            _mm256_mul_pd(x, _mm256_set1_pd(XD_SC_INV_PIO2)), _mm256_set1_pd(0.5)));
        __m256d r = _mm256_sub_pd(x, _mm256_mul_pd(k, _mm256_set1_pd(XD_SC_P1)));
        r = _mm256_sub_pd(r, _mm256_mul_pd(k, _mm256_set1_pd(XD_SC_P2)));
        r = _mm256_sub_pd(r, _mm256_mul_pd(k, _mm256_set1_pd(XD_SC_P3)));
        const __m256d z = _mm256_mul_pd(r, r);
    #define XD_STEP(p, c) p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(c))
        __m256d ps = _mm256_set1_pd(XD_S17);
        XD_STEP(ps, XD_S15); XD_STEP(ps, XD_S13); XD_STEP(ps, XD_S11); XD_STEP(ps, XD_S9);
        XD_STEP(ps, XD_S7); XD_STEP(ps, XD_S5); XD_STEP(ps, XD_S3);
        __m256d pc = _mm256_set1_pd(XD_C18);
        XD_STEP(pc, XD_C16); XD_STEP(pc, XD_C14); XD_STEP(pc, XD_C12); XD_STEP(pc, XD_C10);
        XD_STEP(pc, XD_C8); XD_STEP(pc, XD_C6); XD_STEP(pc, XD_C4);
    #undef XD_STEP
        const __m256d sr = _mm256_add_pd(r, _mm256_mul_pd(_mm256_mul_pd(r, z), ps));
        const __m256d cr = _mm256_add_pd(
            _mm256_sub_pd(_mm256_set1_pd(1.0), _mm256_mul_pd(_mm256_set1_pd(0.5), z)),
            _mm256_mul_pd(_mm256_mul_pd(z, z), pc));
        const __m256d m = _mm256_sub_pd(k, _mm256_mul_pd(_mm256_set1_pd(4.0), _mm256_floor_pd(
            _mm256_mul_pd(k, _mm256_set1_pd(0.25)))));
        const __m256d m1 = _mm256_cmp_pd(m, _mm256_set1_pd(1.0), _CMP_EQ_OQ);
        const __m256d m2 = _mm256_cmp_pd(m, _mm256_set1_pd(2.0), _CMP_EQ_OQ);
        const __m256d m3 = _mm256_cmp_pd(m, _mm256_set1_pd(3.0), _CMP_EQ_OQ);
        const __m256d odd = _mm256_or_pd(m1, m3);
        const __m256d sw = _mm256_blendv_pd(sr, cr, odd), cw = _mm256_blendv_pd(cr, sr, odd);
        _mm256_storeu_pd(s_, _mm256_xor_pd(sw, _mm256_and_pd(_mm256_or_pd(m2, m3), sgn)));
        _mm256_storeu_pd(c_, _mm256_xor_pd(cw, _mm256_and_pd(_mm256_or_pd(m1, m2), sgn)));
    }
    #else
    #define XD_VSINCOS 0
    static void xd_sincos4(const double *x, double *s, double *c) {
        for (int j = 0; j < 4; j++) xd_sincos1(x[j], s + j, c + j);
    }
    #endif
    /* s[k], c[k] = sin, cos of x[k] for k < n; on 4 lanes when vec (xd_avx2_usable), the
       last 1-3 values through a padded block of 4 */
    static inline void xd_sincos_n(int n, const double *x, double *s, double *c, int vec) {
        int k = 0;
        if (XD_VSINCOS && vec) {
            for (; k + 4 <= n; k += 4) xd_sincos4(x + k, s + k, c + k);
            if (k < n) {
                double bx[4] = {0.0, 0.0, 0.0, 0.0}, bs[4], bc[4];
                for (int j = 0; j < n - k; j++) bx[j] = x[k + j];
                xd_sincos4(bx, bs, bc);
                for (int j = 0; j < n - k; j++) { s[k + j] = bs[j]; c[k + j] = bc[j]; }
            }
            return;
        }
        for (; k < n; k++) xd_sincos1(x[k], s + k, c + k);
    }
    """
    void sincos1 "xd_sincos1" (double x, double* s, double* c) noexcept nogil
    void sincos_n "xd_sincos_n" (int n, const double* x, double* s, double* c,
                                 int vec) noexcept nogil
