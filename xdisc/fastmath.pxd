# cython: language_level=3
"""Fast kernels shared by the simulator (C, inlined; no global state).

Every lane kernel repeats its scalar kernel's IEEE operations lane by lane (selections instead
of branches), so results are bit-identical whichever path a CPU takes
(``tests/test_xdisc_kernels.py``).

* ``fast_atan2(y, x)``: octant reduction plus an odd degree-15 least-squares polynomial on
  ``[0, tan(pi/8)]``; absolute error below 3e-13 rad against ``atan2`` (tested), about 4x
  faster.  Used for sensor bearings, where 1e-12 rad is far below any physical meaning.
  ``xd_atan2_4`` / ``xd_asin_4``: the same on 4 lanes (AVX2, no FMA), for the camera.
* ``fast_asin(s)`` for s in [0, 1]: an odd polynomial up to 0.5 (robots that do not overlap
  subtend at most asin(0.5)), else ``fast_atan2(s, sqrt(1 - s^2))``; error below 3e-13.
* ``dense_rows``: the network's sums for several robots in one call (row r: its own weight
  table, or one shared table): per column, from ``acc = 0``, ``acc = fma(src[i], w[i][j], acc)``
  for i = 0, 1, ..., then ``acc + bias[j]``; no source is skipped.  C99 ``fma`` in the scalar
  path; for 16-column rows FMA lanes, 4 robots per pass on AVX-512F (8 accumulator chains),
  2 on AVX2 + FMA (also 8).  The same operations on every path (``dense_lanes``: 8, 4, 0).
* ``tanh_rows``: the network's tanh ``(1 - t)/(1 + t)``, ``t = exp(-2|x|)``, over rows of
  values without branches.  Where the CPU has AVX2 and FMA it runs on 4 lanes (8 with
  AVX-512F) with an exp that repeats glibc's ``exp`` operation by operation (the algorithm,
  constants and 128-entry table of glibc's exp, which comes from ARM's optimized-routines;
  our own lane code), so every value is bit-identical to the scalar libm call;
  ``vexp_usable`` checks the CPU and compares the lanes with libm at start-up (else: scalar
  calls).
"""

cdef extern from *:
    """
    #include <math.h>
    /* the coefficients are shared by the scalar kernels and their 4-lane versions below */
    #define XD_AT_T8 0.41421356237309503            /* tan(pi/8) */
    #define XD_AT_PI4 0.78539816339744831
    #define XD_AT_PI2 1.5707963267948966
    #define XD_AT_PI 3.141592653589793
    #define XD_AT_C0 -0.03703704197053977
    #define XD_AT_C1 0.06936029122280779
    #define XD_AT_C2 -0.08983264645123265
    #define XD_AT_C3 0.1110233441631662
    #define XD_AT_C4 -0.14285317277672627
    #define XD_AT_C5 0.19999991087079985
    #define XD_AT_C6 -0.33333333260432135
    #define XD_AS_C0 0.033193943266707666
    #define XD_AS_C1 -0.0042987696069473995
    #define XD_AS_C2 0.019334638959826365
    #define XD_AS_C3 0.016290773278321763
    #define XD_AS_C4 0.022500488054449208
    #define XD_AS_C5 0.030372529243715765
    #define XD_AS_C6 0.04464325491458892
    #define XD_AS_C7 0.07499999146630634
    #define XD_AS_C8 0.16666666673417238
    static inline double xd_fast_atan2(double y, double x) {
        const double ax = fabs(x), ay = fabs(y);
        const double mx = ax > ay ? ax : ay, mn = ax > ay ? ay : ax;
        if (mx == 0.0) return 0.0;
        /* the octant reduction by selections (both candidates computed), not branches */
        const double a0 = mn / mx, a1 = (a0 - 1.0) / (a0 + 1.0);
        const int big = a0 > XD_AT_T8;
        const double a = big ? a1 : a0, base = big ? XD_AT_PI4 : 0.0;
        const double z = a * a;
        double p = XD_AT_C0;
        p = p * z + XD_AT_C1;
        p = p * z + XD_AT_C2;
        p = p * z + XD_AT_C3;
        p = p * z + XD_AT_C4;
        p = p * z + XD_AT_C5;
        p = p * z + XD_AT_C6;
        const double r0 = base + (a + a * z * p), r1 = XD_AT_PI2 - r0;
        const double r2 = ay > ax ? r1 : r0, r3 = XD_AT_PI - r2;
        const double r = x < 0.0 ? r3 : r2;
        return y < 0.0 ? -r : r;
    }
    static inline double xd_fast_asin(double s) {
        if (s > 0.5) return xd_fast_atan2(s, sqrt(1.0 - s * s));
        const double z = s * s;      /* odd polynomial, least squares on [0, 0.5]: < 3e-14 */
        double p = XD_AS_C0;
        p = p * z + XD_AS_C1;
        p = p * z + XD_AS_C2;
        p = p * z + XD_AS_C3;
        p = p * z + XD_AS_C4;
        p = p * z + XD_AS_C5;
        p = p * z + XD_AS_C6;
        p = p * z + XD_AS_C7;
        p = p * z + XD_AS_C8;
        return s + s * z * p;
    }
    /* tanh(z[j]) for j < n as (1 - t)/(1 + t), t = exp(-2|z|), with the sign of z: the values of
       network.pxd's fast_tanh, without branches.  |z| is capped at 19.5, where
       t = exp(-39) < 2^-54 already makes the quotient exactly 1, so saturated units give
       exactly +-1 as before; NaN stays NaN. */
    static inline void xd_tanh_block(const double *restrict z, double *restrict out, int n) {
        double t[16];
        for (int k = 0; k < n; k += 16) {
            const int m = n - k < 16 ? n - k : 16;
            for (int j = 0; j < m; j++) {
                double ax = fabs(z[k + j]);
                ax = ax > 19.5 ? 19.5 : ax;
                t[j] = exp(-2.0 * ax);
            }
            for (int j = 0; j < m; j++) {
                const double y = (1.0 - t[j]) / (1.0 + t[j]);
                out[k + j] = z[k + j] >= 0.0 ? y : -y;
            }
        }
    }
    /* --- exp and tanh on 4 lanes (AVX2 + FMA), bit-identical to libm ---------------------
       glibc (2.28 and later) computes exp(x) as 2^(k/N) exp(r), N = 128 (ARM's optimized-
       routines algorithm); on CPUs with AVX2 and FMA it runs the build of that code compiled
       with FMA contraction (__exp_fma).  xd_vexp4 repeats those operations lane by lane:
       the same constants, the same table, the same fused multiply-adds in the same places,
       so each lane rounds exactly as the scalar call.  Lanes off the main path (|x| < 2^-54,
       |x| >= 512, NaN) are handed to libm's exp.  Table: tab[2k] = bits of the double
       nearest (2^(k/N) - H)/H, tab[2k+1] = bits of H - (k << 45), H = the double nearest
       2^(k/N) (tests/test_xdisc_kernels.py rebuilds it).  xd_vexp_usable checks the CPU and
       compares the lanes with libm's exp on 4096 arguments (the simulator uses the lanes only
       if they all agree: another libm or a CPU without FMA keeps the scalar calls). */
    #if defined(__GNUC__) && defined(__x86_64__)
    #include <immintrin.h>
    #include <stdlib.h>
    #include <string.h>
    #define XD_VEXP 1
    static const unsigned long long xd_exp_tab[256] = {
        0x0000000000000000ULL, 0x3ff0000000000000ULL, 0x3c9b3b4f1a88bf6eULL, 0x3feff63da9fb3335ULL,
        0xbc7160139cd8dc5dULL, 0x3fefec9a3e778061ULL, 0xbc905e7a108766d1ULL, 0x3fefe315e86e7f85ULL,
        0x3c8cd2523567f613ULL, 0x3fefd9b0d3158574ULL, 0xbc8bce8023f98efaULL, 0x3fefd06b29ddf6deULL,
        0x3c60f74e61e6c861ULL, 0x3fefc74518759bc8ULL, 0x3c90a3e45b33d399ULL, 0x3fefbe3ecac6f383ULL,
        0x3c979aa65d837b6dULL, 0x3fefb5586cf9890fULL, 0x3c8eb51a92fdeffcULL, 0x3fefac922b7247f7ULL,
        0x3c3ebe3d702f9cd1ULL, 0x3fefa3ec32d3d1a2ULL, 0xbc6a033489906e0bULL, 0x3fef9b66affed31bULL,
        0xbc9556522a2fbd0eULL, 0x3fef9301d0125b51ULL, 0xbc5080ef8c4eea55ULL, 0x3fef8abdc06c31ccULL,
        0xbc91c923b9d5f416ULL, 0x3fef829aaea92de0ULL, 0x3c80d3e3e95c55afULL, 0x3fef7a98c8a58e51ULL,
        0xbc801b15eaa59348ULL, 0x3fef72b83c7d517bULL, 0xbc8f1ff055de323dULL, 0x3fef6af9388c8deaULL,
        0x3c8b898c3f1353bfULL, 0x3fef635beb6fcb75ULL, 0xbc96d99c7611eb26ULL, 0x3fef5be084045cd4ULL,
        0x3c9aecf73e3a2f60ULL, 0x3fef54873168b9aaULL, 0xbc8fe782cb86389dULL, 0x3fef4d5022fcd91dULL,
        0x3c8a6f4144a6c38dULL, 0x3fef463b88628cd6ULL, 0x3c807a05b0e4047dULL, 0x3fef3f49917ddc96ULL,
        0x3c968efde3a8a894ULL, 0x3fef387a6e756238ULL, 0x3c875e18f274487dULL, 0x3fef31ce4fb2a63fULL,
        0x3c80472b981fe7f2ULL, 0x3fef2b4565e27cddULL, 0xbc96b87b3f71085eULL, 0x3fef24dfe1f56381ULL,
        0x3c82f7e16d09ab31ULL, 0x3fef1e9df51fdee1ULL, 0xbc3d219b1a6fbffaULL, 0x3fef187fd0dad990ULL,
        0x3c8b3782720c0ab4ULL, 0x3fef1285a6e4030bULL, 0x3c6e149289cecb8fULL, 0x3fef0cafa93e2f56ULL,
        0x3c834d754db0abb6ULL, 0x3fef06fe0a31b715ULL, 0x3c864201e2ac744cULL, 0x3fef0170fc4cd831ULL,
        0x3c8fdd395dd3f84aULL, 0x3feefc08b26416ffULL, 0xbc86a3803b8e5b04ULL, 0x3feef6c55f929ff1ULL,
        0xbc924aedcc4b5068ULL, 0x3feef1a7373aa9cbULL, 0xbc9907f81b512d8eULL, 0x3feeecae6d05d866ULL,
        0xbc71d1e83e9436d2ULL, 0x3feee7db34e59ff7ULL, 0xbc991919b3ce1b15ULL, 0x3feee32dc313a8e5ULL,
        0x3c859f48a72a4c6dULL, 0x3feedea64c123422ULL, 0xbc9312607a28698aULL, 0x3feeda4504ac801cULL,
        0xbc58a78f4817895bULL, 0x3feed60a21f72e2aULL, 0xbc7c2c9b67499a1bULL, 0x3feed1f5d950a897ULL,
        0x3c4363ed60c2ac11ULL, 0x3feece086061892dULL, 0x3c9666093b0664efULL, 0x3feeca41ed1d0057ULL,
        0x3c6ecce1daa10379ULL, 0x3feec6a2b5c13cd0ULL, 0x3c93ff8e3f0f1230ULL, 0x3feec32af0d7d3deULL,
        0x3c7690cebb7aafb0ULL, 0x3feebfdad5362a27ULL, 0x3c931dbdeb54e077ULL, 0x3feebcb299fddd0dULL,
        0xbc8f94340071a38eULL, 0x3feeb9b2769d2ca7ULL, 0xbc87deccdc93a349ULL, 0x3feeb6daa2cf6642ULL,
        0xbc78dec6bd0f385fULL, 0x3feeb42b569d4f82ULL, 0xbc861246ec7b5cf6ULL, 0x3feeb1a4ca5d920fULL,
        0x3c93350518fdd78eULL, 0x3feeaf4736b527daULL, 0x3c7b98b72f8a9b05ULL, 0x3feead12d497c7fdULL,
        0x3c9063e1e21c5409ULL, 0x3feeab07dd485429ULL, 0x3c34c7855019c6eaULL, 0x3feea9268a5946b7ULL,
        0x3c9432e62b64c035ULL, 0x3feea76f15ad2148ULL, 0xbc8ce44a6199769fULL, 0x3feea5e1b976dc09ULL,
        0xbc8c33c53bef4da8ULL, 0x3feea47eb03a5585ULL, 0xbc845378892be9aeULL, 0x3feea34634ccc320ULL,
        0xbc93cedd78565858ULL, 0x3feea23882552225ULL, 0x3c5710aa807e1964ULL, 0x3feea155d44ca973ULL,
        0xbc93b3efbf5e2228ULL, 0x3feea09e667f3bcdULL, 0xbc6a12ad8734b982ULL, 0x3feea012750bdabfULL,
        0xbc6367efb86da9eeULL, 0x3fee9fb23c651a2fULL, 0xbc80dc3d54e08851ULL, 0x3fee9f7df9519484ULL,
        0xbc781f647e5a3ecfULL, 0x3fee9f75e8ec5f74ULL, 0xbc86ee4ac08b7db0ULL, 0x3fee9f9a48a58174ULL,
        0xbc8619321e55e68aULL, 0x3fee9feb564267c9ULL, 0x3c909ccb5e09d4d3ULL, 0x3feea0694fde5d3fULL,
        0xbc7b32dcb94da51dULL, 0x3feea11473eb0187ULL, 0x3c94ecfd5467c06bULL, 0x3feea1ed0130c132ULL,
        0x3c65ebe1abd66c55ULL, 0x3feea2f336cf4e62ULL, 0xbc88a1c52fb3cf42ULL, 0x3feea427543e1a12ULL,
        0xbc9369b6f13b3734ULL, 0x3feea589994cce13ULL, 0xbc805e843a19ff1eULL, 0x3feea71a4623c7adULL,
        0xbc94d450d872576eULL, 0x3feea8d99b4492edULL, 0x3c90ad675b0e8a00ULL, 0x3feeaac7d98a6699ULL,
        0x3c8db72fc1f0eab4ULL, 0x3feeace5422aa0dbULL, 0xbc65b6609cc5e7ffULL, 0x3feeaf3216b5448cULL,
        0x3c7bf68359f35f44ULL, 0x3feeb1ae99157736ULL, 0xbc93091fa71e3d83ULL, 0x3feeb45b0b91ffc6ULL,
        0xbc5da9b88b6c1e29ULL, 0x3feeb737b0cdc5e5ULL, 0xbc6c23f97c90b959ULL, 0x3feeba44cbc8520fULL,
        0xbc92434322f4f9aaULL, 0x3feebd829fde4e50ULL, 0xbc85ca6cd7668e4bULL, 0x3feec0f170ca07baULL,
        0x3c71affc2b91ce27ULL, 0x3feec49182a3f090ULL, 0x3c6dd235e10a73bbULL, 0x3feec86319e32323ULL,
        0xbc87c50422622263ULL, 0x3feecc667b5de565ULL, 0x3c8b1c86e3e231d5ULL, 0x3feed09bec4a2d33ULL,
        0xbc91bbd1d3bcbb15ULL, 0x3feed503b23e255dULL, 0x3c90cc319cee31d2ULL, 0x3feed99e1330b358ULL,
        0x3c8469846e735ab3ULL, 0x3feede6b5579fdbfULL, 0xbc82dfcd978e9db4ULL, 0x3feee36bbfd3f37aULL,
        0x3c8c1a7792cb3387ULL, 0x3feee89f995ad3adULL, 0xbc907b8f4ad1d9faULL, 0x3feeee07298db666ULL,
        0xbc55c3d956dcaebaULL, 0x3feef3a2b84f15fbULL, 0xbc90a40e3da6f640ULL, 0x3feef9728de5593aULL,
        0xbc68d6f438ad9334ULL, 0x3feeff76f2fb5e47ULL, 0xbc91eee26b588a35ULL, 0x3fef05b030a1064aULL,
        0x3c74ffd70a5fddcdULL, 0x3fef0c1e904bc1d2ULL, 0xbc91bdfbfa9298acULL, 0x3fef12c25bd71e09ULL,
        0x3c736eae30af0cb3ULL, 0x3fef199bdd85529cULL, 0x3c8ee3325c9ffd94ULL, 0x3fef20ab5fffd07aULL,
        0x3c84e08fd10959acULL, 0x3fef27f12e57d14bULL, 0x3c63cdaf384e1a67ULL, 0x3fef2f6d9406e7b5ULL,
        0x3c676b2c6c921968ULL, 0x3fef3720dcef9069ULL, 0xbc808a1883ccb5d2ULL, 0x3fef3f0b555dc3faULL,
        0xbc8fad5d3ffffa6fULL, 0x3fef472d4a07897cULL, 0xbc900dae3875a949ULL, 0x3fef4f87080d89f2ULL,
        0x3c74a385a63d07a7ULL, 0x3fef5818dcfba487ULL, 0xbc82919e2040220fULL, 0x3fef60e316c98398ULL,
        0x3c8e5a50d5c192acULL, 0x3fef69e603db3285ULL, 0x3c843a59ac016b4bULL, 0x3fef7321f301b460ULL,
        0xbc82d52107b43e1fULL, 0x3fef7c97337b9b5fULL, 0xbc892ab93b470dc9ULL, 0x3fef864614f5a129ULL,
        0x3c74b604603a88d3ULL, 0x3fef902ee78b3ff6ULL, 0x3c83c5ec519d7271ULL, 0x3fef9a51fbc74c83ULL,
        0xbc8ff7128fd391f0ULL, 0x3fefa4afa2a490daULL, 0xbc8dae98e223747dULL, 0x3fefaf482d8e67f1ULL,
        0x3c8ec3bc41aa2008ULL, 0x3fefba1bee615a27ULL, 0x3c842b94c3a9eb32ULL, 0x3fefc52b376bba97ULL,
        0x3c8a64a931d185eeULL, 0x3fefd0765b6e4540ULL, 0xbc8e37bae43be3edULL, 0x3fefdbfdad9cbe14ULL,
        0x3c77893b4d91cd9dULL, 0x3fefe7c1819e90d8ULL, 0x3c5305c14160cc89ULL, 0x3feff3c22b8f71f1ULL,
    };
    __attribute__((target("avx2,fma")))
    static inline __m256d xd_vexp4(__m256d a) {
        const __m256d shift = _mm256_set1_pd(0x1.8p52);
        const __m256d aa = _mm256_and_pd(a, _mm256_castsi256_pd(
            _mm256_set1_epi64x(0x7fffffffffffffffLL)));
        const __m256d off = _mm256_or_pd(_mm256_cmp_pd(aa, _mm256_set1_pd(0x1p-54), _CMP_NGE_UQ),
                                         _mm256_cmp_pd(aa, _mm256_set1_pd(512.0), _CMP_GE_OQ));
        __m256d kd = _mm256_fmadd_pd(a, _mm256_set1_pd(0x1.71547652b82fep0 * 128), shift);
        const __m256i ki = _mm256_castpd_si256(kd);
        kd = _mm256_sub_pd(kd, shift);
        __m256d r = _mm256_fmadd_pd(kd, _mm256_set1_pd(-0x1.62e42fefa0000p-8), a);
        r = _mm256_fmadd_pd(kd, _mm256_set1_pd(-0x1.cf79abc9e3b3ap-47), r);
        const __m256i idx = _mm256_slli_epi64(_mm256_and_si256(ki, _mm256_set1_epi64x(127)), 1);
        const __m256d tail = _mm256_i64gather_pd((const double *)xd_exp_tab, idx, 8);
        const __m256i sbits = _mm256_add_epi64(
            _mm256_i64gather_epi64((const long long *)(xd_exp_tab + 1), idx, 8),
            _mm256_slli_epi64(ki, 45));
        const __m256d p23 = _mm256_fmadd_pd(r, _mm256_set1_pd(0x1.555555555543cp-3),
                                            _mm256_set1_pd(0x1.ffffffffffdbdp-2));
        const __m256d rt = _mm256_add_pd(r, tail);
        const __m256d r2 = _mm256_mul_pd(r, r);
        const __m256d p45 = _mm256_fmadd_pd(r, _mm256_set1_pd(0x1.1111167a4d017p-7),
                                            _mm256_set1_pd(0x1.55555cf172b91p-5));
        const __m256d t1 = _mm256_fmadd_pd(p23, r2, rt);
        const __m256d tmp = _mm256_fmadd_pd(_mm256_mul_pd(r2, r2), p45, t1);
        const __m256d scale = _mm256_castsi256_pd(sbits);
        __m256d res = _mm256_fmadd_pd(scale, tmp, scale);
        if (!_mm256_testz_pd(off, off)) {
            double av[4], rv[4];
            const int m = _mm256_movemask_pd(off);
            _mm256_storeu_pd(av, a);
            _mm256_storeu_pd(rv, res);
            for (int l = 0; l < 4; l++)
                if (m >> l & 1) rv[l] = exp(av[l]);
            res = _mm256_loadu_pd(rv);
        }
        return res;
    }
    /* xd_tanh_block on 4 lanes over nrows rows (z row r at z + r*zs, out row r at
       out + r*os): the same operations, so the same values; one flat loop, so that the
       latency of one block overlaps with the next. */
    __attribute__((target("avx2,fma")))
    static void xd_tanh_rows_avx2(const double *restrict z, int zs, double *restrict out,
                                  int os, int count, int nrows) {
        const __m256d one = _mm256_set1_pd(1.0);
        const __m256d sign = _mm256_castsi256_pd(_mm256_set1_epi64x((long long)0x8000000000000000ULL));
        const __m256i lane = _mm256_setr_epi64x(0, 1, 2, 3);
        for (int r = 0; r < nrows; r++) {
            const double *zr = z + (long)r * zs;
            double *outr = out + (long)r * os;
            for (int j = 0; j < count; j += 4) {
                const __m256i mask = _mm256_cmpgt_epi64(_mm256_set1_epi64x(count - j), lane);
                __m256d x = _mm256_blendv_pd(one, _mm256_maskload_pd(zr + j, mask),
                                             _mm256_castsi256_pd(mask));
                const __m256d ax = _mm256_min_pd(_mm256_set1_pd(19.5), _mm256_andnot_pd(sign, x));
                const __m256d t = xd_vexp4(_mm256_mul_pd(_mm256_set1_pd(-2.0), ax));
                __m256d y = _mm256_div_pd(_mm256_sub_pd(one, t), _mm256_add_pd(one, t));
                y = _mm256_xor_pd(y, _mm256_and_pd(
                    _mm256_cmp_pd(x, _mm256_setzero_pd(), _CMP_NGE_UQ), sign));
                _mm256_maskstore_pd(outr + j, mask, y);
            }
        }
    }
    /* xd_vexp4 and xd_tanh_rows_avx2 on 8 lanes (AVX-512F): the same operations */
    __attribute__((target("avx512f")))
    static inline __m512d xd_vexp8(__m512d a) {
        const __m512d shift = _mm512_set1_pd(0x1.8p52);
        const __m512d aa = _mm512_abs_pd(a);
        const __mmask8 off = _mm512_cmp_pd_mask(aa, _mm512_set1_pd(0x1p-54), _CMP_NGE_UQ)
                             | _mm512_cmp_pd_mask(aa, _mm512_set1_pd(512.0), _CMP_GE_OQ);
        __m512d kd = _mm512_fmadd_pd(a, _mm512_set1_pd(0x1.71547652b82fep0 * 128), shift);
        const __m512i ki = _mm512_castpd_si512(kd);
        kd = _mm512_sub_pd(kd, shift);
        __m512d r = _mm512_fmadd_pd(kd, _mm512_set1_pd(-0x1.62e42fefa0000p-8), a);
        r = _mm512_fmadd_pd(kd, _mm512_set1_pd(-0x1.cf79abc9e3b3ap-47), r);
        const __m512i idx = _mm512_slli_epi64(_mm512_and_si512(ki, _mm512_set1_epi64(127)), 1);
        const __m512d tail = _mm512_i64gather_pd(idx, (const double *)xd_exp_tab, 8);
        const __m512i sbits = _mm512_add_epi64(
            _mm512_i64gather_epi64(idx, (const long long *)(xd_exp_tab + 1), 8),
            _mm512_slli_epi64(ki, 45));
        const __m512d p23 = _mm512_fmadd_pd(r, _mm512_set1_pd(0x1.555555555543cp-3),
                                            _mm512_set1_pd(0x1.ffffffffffdbdp-2));
        const __m512d rt = _mm512_add_pd(r, tail);
        const __m512d r2 = _mm512_mul_pd(r, r);
        const __m512d p45 = _mm512_fmadd_pd(r, _mm512_set1_pd(0x1.1111167a4d017p-7),
                                            _mm512_set1_pd(0x1.55555cf172b91p-5));
        const __m512d t1 = _mm512_fmadd_pd(p23, r2, rt);
        const __m512d tmp = _mm512_fmadd_pd(_mm512_mul_pd(r2, r2), p45, t1);
        const __m512d scale = _mm512_castsi512_pd(sbits);
        __m512d res = _mm512_fmadd_pd(scale, tmp, scale);
        if (off) {
            double av[8], rv[8];
            _mm512_storeu_pd(av, a);
            _mm512_storeu_pd(rv, res);
            for (int l = 0; l < 8; l++)
                if (off >> l & 1) rv[l] = exp(av[l]);
            res = _mm512_loadu_pd(rv);
        }
        return res;
    }
    __attribute__((target("avx512f")))
    static void xd_tanh_rows_avx512(const double *restrict z, int zs, double *restrict out,
                                    int os, int count, int nrows) {
        const __m512d one = _mm512_set1_pd(1.0);
        const __m512i sign = _mm512_set1_epi64((long long)0x8000000000000000ULL);
        for (int r = 0; r < nrows; r++) {
            const double *zr = z + (long)r * zs;
            double *outr = out + (long)r * os;
            for (int j = 0; j < count; j += 8) {
                const __mmask8 mask = count - j >= 8 ? 0xff : (__mmask8)((1u << (count - j)) - 1);
                const __m512d x = _mm512_mask_loadu_pd(one, mask, zr + j);
                const __m512d ax = _mm512_min_pd(_mm512_set1_pd(19.5), _mm512_abs_pd(x));
                const __m512d t = xd_vexp8(_mm512_mul_pd(_mm512_set1_pd(-2.0), ax));
                __m512d y = _mm512_div_pd(_mm512_sub_pd(one, t), _mm512_add_pd(one, t));
                const __mmask8 neg = _mm512_cmp_pd_mask(x, _mm512_setzero_pd(), _CMP_NGE_UQ);
                y = _mm512_castsi512_pd(_mm512_mask_xor_epi64(_mm512_castpd_si512(y), neg,
                                                              _mm512_castpd_si512(y), sign));
                _mm512_mask_storeu_pd(outr + j, mask, y);
            }
        }
    }
    /* The self-test: 4096 arguments, alternating blocks of 8 from tanh's range [-39, 0] and
       from [-700, 700] (xorshift64 from a fixed seed); every lane must give libm's bits. */
    #define XD_VEXP_NTEST 4096
    static void xd_vexp_test_args(double *a) {
        unsigned long long s = 0x9E3779B97F4A7C15ULL;
        for (int k = 0; k < XD_VEXP_NTEST; k++) {
            s ^= s << 13; s ^= s >> 7; s ^= s << 17;
            a[k] = ((k >> 3) & 1) ? -39.0 * (double)(s >> 11) * 0x1p-53
                                  : ((double)(s >> 11) * 0x1p-53 - 0.5) * 1400.0;
        }
    }
    static int xd_vexp_matches_libm(const double *a, const double *r) {
        for (int k = 0; k < XD_VEXP_NTEST; k++) {
            const double e = exp(a[k]);
            if (memcmp(&e, &r[k], sizeof(double)) != 0) return 0;
        }
        return 1;
    }
    __attribute__((target("avx2,fma")))
    static void xd_vexp4_all(const double *a, double *r) {
        for (int k = 0; k < XD_VEXP_NTEST; k += 4)
            _mm256_storeu_pd(r + k, xd_vexp4(_mm256_loadu_pd(a + k)));
    }
    __attribute__((target("avx512f")))
    static void xd_vexp8_all(const double *a, double *r) {
        for (int k = 0; k < XD_VEXP_NTEST; k += 8)
            _mm512_storeu_pd(r + k, xd_vexp8(_mm512_loadu_pd(a + k)));
    }
    /* 0: scalar libm calls; 4: 4 lanes (AVX2 + FMA); 8: 8 lanes (AVX-512F), each only if
       the lanes agree with libm's exp on the self-test */
    static int xd_vexp_usable(void) {
        __builtin_cpu_init();
        if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma")) return 0;
        double *a = (double *)malloc(2 * XD_VEXP_NTEST * sizeof(double));
        if (!a) return 0;
        double *r = a + XD_VEXP_NTEST;
        xd_vexp_test_args(a);
        xd_vexp4_all(a, r);
        int lanes = xd_vexp_matches_libm(a, r) ? 4 : 0;
        if (lanes && __builtin_cpu_supports("avx512f")) {
            xd_vexp8_all(a, r);
            if (xd_vexp_matches_libm(a, r)) lanes = 8;
        }
        free(a);
        return lanes;
    }
    static unsigned long long xd_exp_tab_entry(int k) { return xd_exp_tab[k]; }
    #else
    #define XD_VEXP 0
    static unsigned long long xd_exp_tab_entry(int k) { return 0; }
    static int xd_vexp_usable(void) { return 0; }
    static void xd_tanh_rows_avx2(const double *z, int zs, double *out, int os, int count,
                                  int nrows) {
        for (int r = 0; r < nrows; r++) xd_tanh_block(z + (long)r * zs, out + (long)r * os, count);
    }
    static void xd_tanh_rows_avx512(const double *z, int zs, double *out, int os, int count,
                                    int nrows) {
        xd_tanh_rows_avx2(z, zs, out, os, count, nrows);
    }
    #endif
    /* tanh of nrows rows of count values: on vexp lanes (xd_vexp_usable: 0, 4 or 8) */
    static inline void xd_tanh_rows(const double *z, int zs, double *out, int os, int count,
                                    int nrows, int vexp) {
        if (vexp == 8) {
            xd_tanh_rows_avx512(z, zs, out, os, count, nrows);
        } else if (vexp) {
            xd_tanh_rows_avx2(z, zs, out, os, count, nrows);
        } else {
            for (int r = 0; r < nrows; r++)
                xd_tanh_block(z + (long)r * zs, out + (long)r * os, count);
        }
    }
    /* --- xd_fast_atan2 and xd_fast_asin on 4 lanes (AVX2, no FMA) -----------------------
       The same operations as the scalar kernels (IEEE mul/add/sub/div, each rounded
       alone; branches replaced by selecting between both results with the same
       comparisons), so every lane is bit-identical to the scalar call.  xd_avx2_usable:
       whether this CPU runs them. */
    #if defined(__GNUC__) && defined(__x86_64__)
    #define XD_VTRIG 1
    __attribute__((target("avx2")))
    static inline __m256d xd_atan2_4(__m256d y, __m256d x) {
        const __m256d absm = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
        const __m256d sgn = _mm256_castsi256_pd(_mm256_set1_epi64x((long long)0x8000000000000000ULL));
        const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0);
        const __m256d ax = _mm256_and_pd(x, absm), ay = _mm256_and_pd(y, absm);
        const __m256d gt = _mm256_cmp_pd(ax, ay, _CMP_GT_OQ);
        const __m256d mx = _mm256_blendv_pd(ay, ax, gt), mn = _mm256_blendv_pd(ax, ay, gt);
        __m256d a = _mm256_div_pd(mn, mx);
        const __m256d big = _mm256_cmp_pd(a, _mm256_set1_pd(XD_AT_T8), _CMP_GT_OQ);
        a = _mm256_blendv_pd(a, _mm256_div_pd(_mm256_sub_pd(a, one), _mm256_add_pd(a, one)), big);
        const __m256d base = _mm256_and_pd(big, _mm256_set1_pd(XD_AT_PI4));
        const __m256d z = _mm256_mul_pd(a, a);
        __m256d p = _mm256_set1_pd(XD_AT_C0);
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AT_C1));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AT_C2));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AT_C3));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AT_C4));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AT_C5));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AT_C6));
        __m256d r = _mm256_add_pd(base, _mm256_add_pd(a, _mm256_mul_pd(_mm256_mul_pd(a, z), p)));
        r = _mm256_blendv_pd(r, _mm256_sub_pd(_mm256_set1_pd(XD_AT_PI2), r),
                             _mm256_cmp_pd(ay, ax, _CMP_GT_OQ));
        r = _mm256_blendv_pd(r, _mm256_sub_pd(_mm256_set1_pd(XD_AT_PI), r),
                             _mm256_cmp_pd(x, zero, _CMP_LT_OQ));
        r = _mm256_blendv_pd(r, _mm256_xor_pd(r, sgn), _mm256_cmp_pd(y, zero, _CMP_LT_OQ));
        return _mm256_blendv_pd(r, zero, _mm256_cmp_pd(mx, zero, _CMP_EQ_OQ));
    }
    __attribute__((target("avx2")))
    static inline __m256d xd_asin_4(__m256d s) {
        const __m256d z = _mm256_mul_pd(s, s);
        __m256d p = _mm256_set1_pd(XD_AS_C0);
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AS_C1));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AS_C2));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AS_C3));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AS_C4));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AS_C5));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AS_C6));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AS_C7));
        p = _mm256_add_pd(_mm256_mul_pd(p, z), _mm256_set1_pd(XD_AS_C8));
        __m256d r = _mm256_add_pd(s, _mm256_mul_pd(_mm256_mul_pd(s, z), p));
        const __m256d wide = _mm256_cmp_pd(s, _mm256_set1_pd(0.5), _CMP_GT_OQ);
        if (!_mm256_testz_pd(wide, wide)) {      /* s > 0.5: overlapping discs only */
            const __m256d one = _mm256_set1_pd(1.0);
            r = _mm256_blendv_pd(r, xd_atan2_4(s, _mm256_sqrt_pd(_mm256_sub_pd(one, z))), wide);
        }
        return r;
    }
    static int xd_avx2_usable(void) {
        __builtin_cpu_init();
        return __builtin_cpu_supports("avx2") ? 1 : 0;
    }
    static int xd_avx512_usable(void) {
        __builtin_cpu_init();
        return __builtin_cpu_supports("avx512f") ? 1 : 0;
    }
    #else
    #define XD_VTRIG 0
    static int xd_avx2_usable(void) { return 0; }
    static int xd_avx512_usable(void) { return 0; }
    #endif
    /* --- the network's dense sums ---------------------------------------------------------
       xd_dense_rows computes nrows independent rows (one per robot).  Row r reads the
       weights wt + r*ws (ws = 0: every row shares one table), the sources src + r*ss and the
       biases bias + r*bs, and writes out + r*os.  Column j < npost of a row is
           acc = 0;  acc = fma(src[i], w[i*npost + j], acc) for i = 0, 1, ..., npre - 1;
           out[j] = acc + bias[j] for j < nb, out[j] = acc for nb <= j < npost
       (one rounding per term, in that order).  Every path performs exactly these IEEE
       operations: C99 fma() (libm's correctly rounded fma on x86 without -mfma, fmadd on
       aarch64), or FMA lanes for 16-column rows, 4 rows per pass on AVX-512F (2 zmm each,
       tails of 1-3) or 2 rows per pass on AVX2 + FMA (4 ymm each, tail of 1), so every
       path gives the same bits on every CPU.  Zero sources are not skipped: with finite
       weights fma(0, w, acc) is acc (up to the sign of a zero acc, identical on all paths),
       and a skip would cost more than the fma it saves. */
    #if defined(__GNUC__) && defined(__x86_64__)
    /* compiled twice, chosen at load time: with FMA instructions (fma() inline and on
       lanes, e.g. for rows wider than 16) and for the baseline ISA (libm's fma) */
    #define XD_FMA_CLONES __attribute__((target_clones("fma", "default")))
    #else
    #define XD_FMA_CLONES
    #endif
    XD_FMA_CLONES
    static void xd_dense_row(const double *restrict w, const double *restrict src,
                             int npre, int npost, double *restrict out,
                             const double *restrict bias, int nb) {
        if (npost == 16) {          /* 16 accumulators (vectorised where fma has lanes) */
            double acc[16];
            for (int j = 0; j < 16; j++) acc[j] = 0.0;
            for (int i = 0; i < npre; i++) {
                const double a = src[i];
                const double *restrict row = w + (long)i * 16;
                for (int j = 0; j < 16; j++) acc[j] = fma(a, row[j], acc[j]);
            }
            for (int j = 0; j < nb; j++) out[j] = acc[j] + bias[j];
            for (int j = nb; j < 16; j++) out[j] = acc[j];
            return;
        }
        for (int j = 0; j < npost; j++) out[j] = 0.0;
        for (int i = 0; i < npre; i++) {
            const double a = src[i];
            const double *restrict row = w + (long)i * npost;
            for (int j = 0; j < npost; j++) out[j] = fma(a, row[j], out[j]);
        }
        for (int j = 0; j < nb; j++) out[j] = out[j] + bias[j];
    }
    #if defined(__GNUC__) && defined(__x86_64__)
    #define XD_VDENSE 1
    /* m (1..4, a constant once inlined) rows of 16 columns on AVX-512F: 2m independent FMA
       chains; ws = 0 is a constant in the shared-table instances, so that the rows can
       share the weight loads */
    __attribute__((target("avx512f"), always_inline))
    static inline void xd_dense16_avx512_m(const double *wt, long ws, const double *src,
                                           int ss, int npre, double *out, int os,
                                           const double *bias, int bs, int nb, const int m) {
        __m512d lo[4], hi[4];
        for (int k = 0; k < m; k++) lo[k] = hi[k] = _mm512_setzero_pd();
        for (int i = 0; i < npre; i++) {
            for (int k = 0; k < m; k++) {
                const double *row = wt + k * ws + (long)i * 16;
                const __m512d a = _mm512_set1_pd(src[(long)k * ss + i]);
                lo[k] = _mm512_fmadd_pd(a, _mm512_loadu_pd(row), lo[k]);
                hi[k] = _mm512_fmadd_pd(a, _mm512_loadu_pd(row + 8), hi[k]);
            }
        }
        const __mmask8 m0 = nb >= 8 ? 0xff : nb <= 0 ? 0 : (__mmask8)((1u << nb) - 1);
        const __mmask8 m1 = nb >= 16 ? 0xff : nb <= 8 ? 0 : (__mmask8)((1u << (nb - 8)) - 1);
        for (int k = 0; k < m; k++) {
            const double *b = bias + (long)k * bs;
            double *o = out + (long)k * os;
            _mm512_storeu_pd(o, _mm512_mask_add_pd(lo[k], m0, lo[k],
                                                   _mm512_maskz_loadu_pd(m0, b)));
            _mm512_storeu_pd(o + 8, _mm512_mask_add_pd(hi[k], m1, hi[k],
                                                       _mm512_maskz_loadu_pd(m1, b + 8)));
        }
    }
    #define XD_D512(WS, M) xd_dense16_avx512_m(wt + (long)r * ws, WS, src + (long)r * ss, ss, \
        npre, out + (long)r * os, os, bias + (long)r * bs, bs, nb, M)
    __attribute__((target("avx512f")))
    static void xd_dense16_rows_avx512(const double *wt, long ws, const double *src, int ss,
                                       int npre, double *out, int os, const double *bias,
                                       int bs, int nb, int nrows) {
        int r = 0;
        if (ws == 0) {
            for (; r + 4 <= nrows; r += 4) XD_D512(0, 4);
            switch (nrows - r) {
                case 3: XD_D512(0, 3); break;
                case 2: XD_D512(0, 2); break;
                case 1: XD_D512(0, 1); break;
            }
        } else {
            for (; r + 4 <= nrows; r += 4) XD_D512(ws, 4);
            switch (nrows - r) {
                case 3: XD_D512(ws, 3); break;
                case 2: XD_D512(ws, 2); break;
                case 1: XD_D512(ws, 1); break;
            }
        }
    }
    #undef XD_D512
    /* m (1 or 2) rows of 16 columns on AVX2 + FMA: 4m independent FMA chains */
    __attribute__((target("avx2,fma"), always_inline))
    static inline void xd_dense16_avx2_m(const double *wt, long ws, const double *src, int ss,
                                         int npre, double *out, int os, const double *bias,
                                         int bs, int nb, const int m) {
        __m256d acc[2][4];
        for (int k = 0; k < m; k++)
            for (int q = 0; q < 4; q++) acc[k][q] = _mm256_setzero_pd();
        for (int i = 0; i < npre; i++) {
            for (int k = 0; k < m; k++) {
                const double *row = wt + k * ws + (long)i * 16;
                const __m256d a = _mm256_broadcast_sd(src + (long)k * ss + i);
                for (int q = 0; q < 4; q++)
                    acc[k][q] = _mm256_fmadd_pd(a, _mm256_loadu_pd(row + 4 * q), acc[k][q]);
            }
        }
        const __m256i lane = _mm256_setr_epi64x(0, 1, 2, 3);
        for (int q = 0; q < 4; q++) {
            const __m256i mask = _mm256_cmpgt_epi64(_mm256_set1_epi64x(nb - 4 * q), lane);
            for (int k = 0; k < m; k++) {
                const __m256d b = _mm256_maskload_pd(bias + (long)k * bs + 4 * q, mask);
                _mm256_storeu_pd(out + (long)k * os + 4 * q,
                                 _mm256_blendv_pd(acc[k][q], _mm256_add_pd(acc[k][q], b),
                                                  _mm256_castsi256_pd(mask)));
            }
        }
    }
    #define XD_D256(WS, M) xd_dense16_avx2_m(wt + (long)r * ws, WS, src + (long)r * ss, ss, \
        npre, out + (long)r * os, os, bias + (long)r * bs, bs, nb, M)
    __attribute__((target("avx2,fma")))
    static void xd_dense16_rows_avx2(const double *wt, long ws, const double *src, int ss,
                                     int npre, double *out, int os, const double *bias,
                                     int bs, int nb, int nrows) {
        int r = 0;
        if (ws == 0) {
            for (; r + 2 <= nrows; r += 2) XD_D256(0, 2);
            if (r < nrows) XD_D256(0, 1);
        } else {
            for (; r + 2 <= nrows; r += 2) XD_D256(ws, 2);
            if (r < nrows) XD_D256(ws, 1);
        }
    }
    #undef XD_D256
    static int xd_avx2_fma_usable(void) {
        __builtin_cpu_init();
        return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    }
    /* the lanes this CPU gives the dense sums: 8 (AVX-512F), 4 (AVX2 + FMA) or 0 (scalar) */
    static int xd_dense_lanes(void) {
        __builtin_cpu_init();
        if (__builtin_cpu_supports("avx512f")) return 8;
        return xd_avx2_fma_usable() ? 4 : 0;
    }
    #else
    #define XD_VDENSE 0
    static int xd_avx2_fma_usable(void) { return 0; }
    static int xd_dense_lanes(void) { return 0; }
    static void xd_dense16_rows_avx512(const double *wt, long ws, const double *src, int ss,
                                       int npre, double *out, int os, const double *bias,
                                       int bs, int nb, int nrows) {}
    static void xd_dense16_rows_avx2(const double *wt, long ws, const double *src, int ss,
                                     int npre, double *out, int os, const double *bias,
                                     int bs, int nb, int nrows) {}
    #endif
    /* the dense sums of nrows rows (see above); lanes: xd_dense_lanes() or 0 */
    static inline void xd_dense_rows(const double *wt, long ws, const double *src, int ss,
                                     int npre, int npost, double *out, int os,
                                     const double *bias, int bs, int nb, int nrows,
                                     int lanes) {
        if (XD_VDENSE && npost == 16 && lanes == 8) {
            xd_dense16_rows_avx512(wt, ws, src, ss, npre, out, os, bias, bs, nb, nrows);
        } else if (XD_VDENSE && npost == 16 && lanes == 4) {
            xd_dense16_rows_avx2(wt, ws, src, ss, npre, out, os, bias, bs, nb, nrows);
        } else {
            for (int r = 0; r < nrows; r++)
                xd_dense_row(wt + (long)r * ws, src + (long)r * ss, npre, npost,
                             out + (long)r * os, bias + (long)r * bs, nb);
        }
    }
    """
    double fast_atan2 "xd_fast_atan2" (double y, double x) noexcept nogil
    double fast_asin "xd_fast_asin" (double s) noexcept nogil
    void tanh_rows "xd_tanh_rows" (const double* z, int zs, double* out, int os, int count,
                                   int nrows, int vexp) noexcept nogil
    int vexp_usable "xd_vexp_usable" () noexcept nogil
    unsigned long long exp_tab_entry "xd_exp_tab_entry" (int k) noexcept nogil
    int avx2_usable "xd_avx2_usable" () noexcept nogil
    int avx512_usable "xd_avx512_usable" () noexcept nogil
    void dense_rows "xd_dense_rows" (const double* wt, long ws, const double* src, int ss,
                                     int npre, int npost, double* out, int os,
                                     const double* bias, int bs, int nb, int nrows,
                                     int lanes) noexcept nogil
    int dense_lanes "xd_dense_lanes" () noexcept nogil
    int avx2_fma_usable "xd_avx2_fma_usable" () noexcept nogil
