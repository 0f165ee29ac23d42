# cython: language_level=3
"""Fast scalar kernels shared by the simulator (C, inlined; no global state).

* ``fast_atan2(y, x)``: octant reduction plus an odd degree-15 least-squares polynomial on
  ``[0, tan(pi/8)]``; absolute error below 3e-13 rad against ``atan2`` (tested), about 4x
  faster.  Used for sensor bearings, where 1e-12 rad is far below any physical meaning.
* ``fast_asin(s)`` for s in [0, 1]: an odd polynomial up to 0.5 (robots that do not overlap
  subtend at most asin(0.5)), else ``fast_atan2(s, sqrt(1 - s^2))``; error below 3e-13.
* ``dense_block``: ``out[j] = sum_i src[i] * wt[i*npost + j]`` with restrict pointers so that
  the loop over ``j`` vectorises; sums run in increasing ``i`` and skip exact zeros of
  ``src`` (adding ``0 * w`` is a no-op for finite weights).  Blocks of up to 16 receivers
  are padded to 16 columns and use a register-resident kernel compiled for AVX2 and for the
  baseline ISA (``target_clones``).
"""

cdef extern from *:
    """
    #include <math.h>
    static inline double xd_fast_atan2(double y, double x) {
        const double ax = fabs(x), ay = fabs(y);
        const double mx = ax > ay ? ax : ay, mn = ax > ay ? ay : ax;
        if (mx == 0.0) return 0.0;
        double a = mn / mx, base = 0.0;
        if (a > 0.41421356237309503) { a = (a - 1.0) / (a + 1.0); base = 0.78539816339744831; }
        const double z = a * a;
        double p = -0.03703704197053977;
        p = p * z + 0.06936029122280779;
        p = p * z - 0.08983264645123265;
        p = p * z + 0.1110233441631662;
        p = p * z - 0.14285317277672627;
        p = p * z + 0.19999991087079985;
        p = p * z - 0.33333333260432135;
        double r = base + (a + a * z * p);
        if (ay > ax) r = 1.5707963267948966 - r;
        if (x < 0.0) r = 3.141592653589793 - r;
        return y < 0.0 ? -r : r;
    }
    static inline double xd_fast_asin(double s) {
        if (s > 0.5) return xd_fast_atan2(s, sqrt(1.0 - s * s));
        const double z = s * s;      /* odd polynomial, least squares on [0, 0.5]: < 3e-14 */
        double p = 0.033193943266707666;
        p = p * z - 0.0042987696069473995;
        p = p * z + 0.019334638959826365;
        p = p * z + 0.016290773278321763;
        p = p * z + 0.022500488054449208;
        p = p * z + 0.030372529243715765;
        p = p * z + 0.04464325491458892;
        p = p * z + 0.07499999146630634;
        p = p * z + 0.16666666673417238;
        return s + s * z * p;
    }
    /* 16 accumulators held in registers; rows of wt padded to 16 columns.  Compiled for
       AVX2 and for the baseline ISA, chosen at load time (same results: only the
       independent columns are processed in parallel, every sum keeps its order). */
    __attribute__((target_clones("avx2", "default")))
    void xd_dense_block16(const double *restrict wt, const double *restrict src,
                          int npre, double *restrict out) {
        double acc[16];
        for (int j = 0; j < 16; j++) acc[j] = 0.0;
        for (int i = 0; i < npre; i++) {
            const double a = src[i];
            if (a == 0.0) continue;
            const double *restrict row = wt + (long)i * 16;
            for (int j = 0; j < 16; j++) acc[j] += a * row[j];
        }
        for (int j = 0; j < 16; j++) out[j] = acc[j];
    }
    static inline void xd_dense_block(const double *restrict wt, const double *restrict src,
                                      int npre, int npost, double *restrict out) {
        if (npost == 16) { xd_dense_block16(wt, src, npre, out); return; }
        for (int j = 0; j < npost; j++) out[j] = 0.0;
        for (int i = 0; i < npre; i++) {
            const double a = src[i];
            if (a == 0.0) continue;
            const double *restrict row = wt + (long)i * npost;
            for (int j = 0; j < npost; j++) out[j] += a * row[j];
        }
    }
    """
    double fast_atan2 "xd_fast_atan2" (double y, double x) noexcept nogil
    double fast_asin "xd_fast_asin" (double s) noexcept nogil
    void dense_block "xd_dense_block" (const double* wt, const double* src, int npre, int npost,
                                       double* out) noexcept nogil
