# cython: language_level=3
"""The reference simulator's camera, reproduced operation by operation (``simulation =
reference``), and the C library's sin/cos of the headings it shares with the moves.

What the reference does (``xdisc/README.md``, "The reference mode"): per observer, the other
robots within range nearest first (ties: the higher index first); per target three rim
points (the ends of the diameter perpendicular to the line of sight, and the nearer
front/rear boundary point), their world angles through ``atan2(..) + pi``, two coloured spans
built with a difference that has the wrong sign beyond pi, normalised and split at 2 pi,
then inserted into one store: a new span is dropped when both its ends lie strictly inside a
stored one, else an end inside a stored span is moved to that span's far end (so a span
enclosing a nearer one is counted whole, twice where they overlap).  The store is walked
with the sector bounds recomputed for every span; a span counts only from a start inside a
sector's [lo, hi) range, a part beyond hi goes to the next range as a new span at the end of
the store.  Values are radians of world angle, rounded once to single precision.

Every quantity that decides a comparison is computed with the C library's ``atan2``, ``sin``
and ``cos`` in the reference's order (its ties are decided by the last bits: a span's end is
often an exact copy of another's).  To spend those calls only where they can matter, each
target is first bounded cheaply: every point of its disc is seen within ``asin(R / d)`` of
the direction to its centre, so every span of it lies in the arc ``theta +- alpha`` (+-
3 alpha when the arc crosses world angle 0, where the reference's difference mirrors), with
a margin of 1e-9 rad over our kernels' error (< 3e-13).  A span changes another only when an
end of one lies strictly inside the other, so a target can change the output only if its
arc meets the field of view (and one of its LEDs is on), or meets the arc of a later target
that can: the others are skipped, which changes no bit of the output.  The exact angles of a
pair are kept while neither robot moved (and the target's heading is unchanged); the
C library's values for a heading are kept while the heading is unchanged (and those for a
move's new heading, which a move undone by a collision tries again the next step).  Large
swarms: each observer's targets are sorted starting from their previous order, and the store
and the kept arcs are scanned 4 at a time (AVX2) for the ones an end or arc meets.
Header-only.
"""

from xdisc.fastmath cimport fast_atan2  # noqa: F401  (xd_fast_atan2, xd_fast_asin and lanes)

cdef extern from *:
    """
    #include <math.h>
    #define XD_RC_TWO_PI (M_PI * 2.0)
    #define XD_RC_HALF_PI (M_PI / 2.0)
    #define XD_RC_MIN_SPAN 0.00174        /* shorter spans are dropped */
    #define XD_RC_MARGIN 1e-9             /* rad: the bounds' margin over our kernels' error */
    #define XD_RC_FEW 16                  /* up to this many robots (or targets before): sorted afresh */
    #define XD_RC_SCAN 8                  /* from this many stored spans: scanned 4 at a time */

    /* The C library's cos/sin of h - pi/2, h + pi/2 and h per robot, kept for the heading
       they were computed for (NaN: none); shared by the moves and the camera. */
    typedef struct {
        double *key_m, *c_m, *s_m;
        double *key_p, *c_p, *s_p;
        double *key_0, *c_0, *s_0;
        double *key_nm, *c_nm, *s_nm;  /* the move's new heading hn: cos/sin of hn -+ pi/2 */
        double *key_np, *c_np, *s_np;  /* (kept for a move undone: the next try is the same) */
    } XdHeadingTrig;

    /* one slot: the C library's cos/sin of angle a, kept for key h (a follows from h) */
    static inline void xd_ht_slot(double *key, double *cv, double *sv, int i, double h,
                                  double a, double *c, double *s) {
        if (key[i] != h) {
            cv[i] = cos(a);
            sv[i] = sin(a);
            key[i] = h;
        }
        *c = cv[i];
        *s = sv[i];
    }
    static inline void xd_ht_minus(XdHeadingTrig *t, int i, double h, double *c, double *s) {
        xd_ht_slot(t->key_m, t->c_m, t->s_m, i, h, h - XD_RC_HALF_PI, c, s);
    }
    static inline void xd_ht_plus(XdHeadingTrig *t, int i, double h, double *c, double *s) {
        xd_ht_slot(t->key_p, t->c_p, t->s_p, i, h, h + XD_RC_HALF_PI, c, s);
    }
    static inline void xd_ht_zero(XdHeadingTrig *t, int i, double h, double *c, double *s) {
        xd_ht_slot(t->key_0, t->c_0, t->s_0, i, h, h, c, s);
    }
    /* cos/sin of hn - pi/2 (hn + pi/2) for the new heading hn of robot i's turning move */
    static inline void xd_ht_next_minus(XdHeadingTrig *t, int i, double hn, double *c,
                                        double *s) {
        xd_ht_slot(t->key_nm, t->c_nm, t->s_nm, i, hn, hn - XD_RC_HALF_PI, c, s);
    }
    static inline void xd_ht_next_plus(XdHeadingTrig *t, int i, double hn, double *c,
                                       double *s) {
        xd_ht_slot(t->key_np, t->c_np, t->s_np, i, hn, hn + XD_RC_HALF_PI, c, s);
    }
    /* a value of the minus (plus) slot computed elsewhere, for heading h */
    static inline void xd_ht_keep_minus(XdHeadingTrig *t, int i, double h, double c, double s) {
        t->key_m[i] = h; t->c_m[i] = c; t->s_m[i] = s;
    }
    static inline void xd_ht_keep_plus(XdHeadingTrig *t, int i, double h, double c, double s) {
        t->key_p[i] = h; t->c_p[i] = c; t->s_p[i] = s;
    }

    typedef struct {
        int n;
        const double *x, *y, *h;
        const unsigned char *red, *blue;
        double S;                    /* sector width (half the field of view) */
        double range2;               /* squared range: targets closer than this */
        XdHeadingTrig *ht;
        double *pd2;                 /* (n * n) squared distances of this step's poses */
        double *pth, *pal;           /* (n * n) bound: direction o -> t in [0, 2 pi), asin(R / d) */
        int *pi_, *pj_;              /* (n * n / 2) scratch: the pairs within range */
        double *pdx, *pdy, *ps;      /* (n * n / 2 + 4) scratch for the lanes */
        int vec;                     /* 4 lanes (AVX2) for the bounds */
        double *pk;                  /* (n * n, 5) per ordered pair: xo yo xt yt ht (NaN: none) */
        double *pa;                  /* (n * n, 4): a1 a2 a3 K for that key */
        int *tg;                     /* (n) one observer's targets, nearest first */
        double *td;                  /* (n) their squared distances (few robots) */
        int *ord, *nord;             /* (n * n), (n): each observer's targets at its last sensing */
        unsigned char *inl;          /* (n) scratch, zero between calls */
        double *tth, *tw;            /* (n) bound: centre and half-width of the target's arc */
        unsigned char *keep;         /* (n) the target can change the output */
        double *mth, *mw;            /* (n) the arcs of the targets kept so far */
        int cap;                     /* store capacity */
        signed char *sc;             /* the store: code (0 black, 1 red, 2 blue), start, end */
        double *sl, *su;
        long long n_targets, n_kept, n_exact;     /* counters (diagnostics) */
        /* the sensing cache: what changed since the previous sensing */
        double *pd2_prev;            /* (n * n) the previous sensing's squared distances */
        double *snap;                /* (n, 5) x y h red blue at the previous sensing */
        unsigned char *chg;          /* (n) since then: 1 position, 2 heading, 4 LEDs changed */
        unsigned char *pb_ok;        /* (n * n) the pair's bounds are those of its positions */
        unsigned char *cam_ok, *ir_ok;   /* (n) the robot's inputs in the buffer are valid */
        long long n_reused;          /* observers whose camera was reused (diagnostics) */
        int reuse;                   /* 1: keep unchanged outputs (0: recompute; tests) */
    } XdRefCam;

    /* Forget every kept output (a new world state that the snapshot may not tell apart). */
    static void xd_refcam_invalidate(XdRefCam *c) {
        for (int i = 0; i < c->n; i++) { c->cam_ok[i] = 0; c->ir_ok[i] = 0; }
        for (int k = 0; k < c->n * c->n; k++) c->pb_ok[k] = 0;
    }
    /* What changed since the previous sensing (bit for bit; NaN counts as changed), the
       snapshot of this one taken (sensing changes no pose or LED), and the previous
       squared distances kept aside. */
    static void xd_refcam_changes(XdRefCam *c) {
        for (int i = 0; i < c->n; i++) {
            double *s = c->snap + 5 * i;
            const double r = (double)c->red[i], b = (double)c->blue[i];
            c->chg[i] = (unsigned char)((!(s[0] == c->x[i] && s[1] == c->y[i]))
                                        | ((!(s[2] == c->h[i])) << 1)
                                        | ((!(s[3] == r && s[4] == b)) << 2));
            s[0] = c->x[i]; s[1] = c->y[i]; s[2] = c->h[i]; s[3] = r; s[4] = b;
        }
        double *t = c->pd2_prev;
        c->pd2_prev = c->pd2;
        c->pd2 = t;
    }
    /* Whether robot o's inputs from robots within squared distance reach2 (now or at the
       previous sensing) are those of its last evaluation: it kept its pose and no robot
       that was or is within reach changed what ``mask`` names (1 position, 2 heading,
       4 LEDs).  By induction over the sensings, its kept outputs are then still exact:
       they depend only on its pose and those robots' states. */
    static inline int xd_refcam_unchanged(const XdRefCam *c, int o, const unsigned char *ok,
                                          double reach2, unsigned char mask) {
        if (!c->reuse || !ok[o] || (c->chg[o] & 3)) return 0;
        const double *D = c->pd2 + o * c->n, *P = c->pd2_prev + o * c->n;
        for (int t = 0; t < c->n; t++)
            if ((c->chg[t] & mask) && (D[t] < reach2 || P[t] < reach2)) return 0;
        return 1;
    }

    /* the difference of two angles, as the reference computes it */
    static inline double xd_rc_delta(double p, double q) {
        double d = q - p;
        if (d > M_PI) d = XD_RC_TWO_PI - d;
        if (d < -M_PI) d = d + XD_RC_TWO_PI;
        return d;
    }
    static inline int xd_rc_in(double a, double L, double U) {
        /* (without branches: the comparisons are cheap, their outcomes unpredictable) */
        return ((L < a) & (a < U)) | ((L + XD_RC_TWO_PI < a) & (a < U + XD_RC_TWO_PI))
               | ((L - XD_RC_TWO_PI < a) & (a < U - XD_RC_TWO_PI));
    }
    #if XD_VTRIG
    /* xd_rc_in of a and of b for 4 stored spans (the scalar operations: the same values) */
    __attribute__((target("avx2")))
    static inline int xd_rc_in2_4(const double *L_, const double *U_, double a, double b) {
        const __m256d L = _mm256_loadu_pd(L_), U = _mm256_loadu_pd(U_);
        const __m256d tp = _mm256_set1_pd(XD_RC_TWO_PI);
        const __m256d Lp = _mm256_add_pd(L, tp), Up = _mm256_add_pd(U, tp);
        const __m256d Lm = _mm256_sub_pd(L, tp), Um = _mm256_sub_pd(U, tp);
        const __m256d va = _mm256_set1_pd(a), vb = _mm256_set1_pd(b);
    #define XD_RC_IN4(v) _mm256_or_pd(_mm256_or_pd( \
            _mm256_and_pd(_mm256_cmp_pd(L, v, _CMP_LT_OQ), _mm256_cmp_pd(v, U, _CMP_LT_OQ)), \
            _mm256_and_pd(_mm256_cmp_pd(Lp, v, _CMP_LT_OQ), _mm256_cmp_pd(v, Up, _CMP_LT_OQ))), \
            _mm256_and_pd(_mm256_cmp_pd(Lm, v, _CMP_LT_OQ), _mm256_cmp_pd(v, Um, _CMP_LT_OQ)))
        const __m256d hit = _mm256_or_pd(XD_RC_IN4(va), XD_RC_IN4(vb));
    #undef XD_RC_IN4
        return _mm256_movemask_pd(hit);
    }
    /* The first stored span from k on (in steps of 4) that holds l or u: len when none of
       the whole groups of 4 does (the rest is left to the scalar loop). */
    __attribute__((target("avx2")))
    static int xd_rc_scan4(const XdRefCam *c, int k, int len, double l, double u) {
        for (; k + 4 <= len; k += 4) {
            const int m = xd_rc_in2_4(c->sl + k, c->su + k, l, u);
            if (m) return k + __builtin_ctz((unsigned)m);
        }
        return k;
    }
    #endif
    static inline void xd_rc_insert(XdRefCam *c, int *len, int code, double l, double u) {
        if ((u - l) < XD_RC_MIN_SPAN) return;
        for (int k = 0; k < *len; k++) {
    #if XD_VTRIG
            /* many stored spans: skip, 4 at a time, those holding neither end (they change
               nothing) */
            if (c->vec && *len - k >= XD_RC_SCAN) {
                k = xd_rc_scan4(c, k, *len, l, u);
                if (k >= *len) break;
            }
    #endif
            const double L = c->sl[k], U = c->su[k];
            const int il = xd_rc_in(l, L, U), iu = xd_rc_in(u, L, U);
            if (il && iu) return;
            if (il) l = U;
            else if (iu) u = L;
        }
        if ((u - l) < XD_RC_MIN_SPAN || *len >= c->cap) return;
        c->sc[*len] = (signed char)code;
        c->sl[*len] = l;
        c->su[*len] = u;
        (*len)++;
    }
    static inline void xd_rc_span(XdRefCam *c, int *len, int code, double s, double e) {
        if (s < 0.0) { s += XD_RC_TWO_PI; e += XD_RC_TWO_PI; }
        if ((e - s) < 0.0) { const double t = s; s = e; e = t; }
        if (e < XD_RC_TWO_PI) {
            xd_rc_insert(c, len, code, s, e);
        } else {
            xd_rc_insert(c, len, code, s, XD_RC_TWO_PI);
            xd_rc_insert(c, len, code, 0.0, e - XD_RC_TWO_PI);
        }
    }
    /* a1 a2 a3 and the boundary case K of target t seen from o, with the C library */
    static void xd_rc_angles(XdRefCam *c, int o, int t, double *a) {
        const double xo = c->x[o], yo = c->y[o], xt = c->x[t], yt = c->y[t], ht = c->h[t];
        double *k = c->pk + 5 * (o * c->n + t), *v = c->pa + 4 * (o * c->n + t);
        const int same_pos = k[0] == xo && k[1] == yo && k[2] == xt && k[3] == yt;
        if (!(same_pos && k[4] == ht)) {
            c->n_exact++;
            if (!same_pos) {
                const double ang = atan2(yt - yo, xt - xo) + M_PI;
                const double v1 = ang - XD_RC_HALF_PI, v2 = ang + XD_RC_HALF_PI;
                const double p1x = xt + cos(v2) * 85.0, p1y = yt + sin(v2) * 85.0;
                const double p3x = xt + cos(v1) * 85.0, p3y = yt + sin(v1) * 85.0;
                v[0] = atan2(yo - p1y, xo - p1x) + M_PI;
                v[2] = atan2(yo - p3y, xo - p3x) + M_PI;
                k[0] = xo; k[1] = yo; k[2] = xt; k[3] = yt;
            }
            double cm, sm, cp, sp;
            xd_ht_minus(c->ht, t, ht, &cm, &sm);
            xd_ht_plus(c->ht, t, ht, &cp, &sp);
            const double b1x = xt + cm * 85.0, b1y = yt + sm * 85.0;
            const double b2x = xt + cp * 85.0, b2y = yt + sp * 85.0;
            const double d1 = (b1x - xo) * (b1x - xo) + (b1y - yo) * (b1y - yo);
            const double d2 = (b2x - xo) * (b2x - xo) + (b2y - yo) * (b2y - yo);
            const int K = d1 <= d2 ? 0 : 1;
            const double p2x = K ? b2x : b1x, p2y = K ? b2y : b1y;
            v[1] = atan2(yo - p2y, xo - p2x) + M_PI;
            v[3] = K;
            k[4] = ht;
        }
        a[0] = v[0]; a[1] = v[1]; a[2] = v[2]; a[3] = v[3];
    }
    /* circular distance of two angles in [0, 2 pi), in [0, pi] */
    static inline double xd_rc_cdist(double a, double b) {
        double d = fabs(a - b);
        return d > M_PI ? XD_RC_TWO_PI - d : d;
    }
    #if XD_VTRIG
    /* Whether the arc th +- w meets one of the arcs mth[j] +- mw[j] of the first whole groups
       of 4 (the scalar test's operations: the same decisions); *done: the arcs tested. */
    __attribute__((target("avx2")))
    static int xd_rc_meets4(const double *mth, const double *mw, int nm, double th, double w,
                            int *done) {
        const __m256d absm = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
        const __m256d vth = _mm256_set1_pd(th), vw = _mm256_set1_pd(w);
        const __m256d pi = _mm256_set1_pd(M_PI), tp = _mm256_set1_pd(XD_RC_TWO_PI);
        const __m256d mg = _mm256_set1_pd(XD_RC_MARGIN);
        int j = 0;
        for (; j + 4 <= nm; j += 4) {
            const __m256d d = _mm256_and_pd(_mm256_sub_pd(vth, _mm256_loadu_pd(mth + j)), absm);
            const __m256d cd = _mm256_blendv_pd(d, _mm256_sub_pd(tp, d),
                                                _mm256_cmp_pd(d, pi, _CMP_GT_OQ));
            const __m256d lim = _mm256_add_pd(_mm256_add_pd(vw, _mm256_loadu_pd(mw + j)), mg);
            if (_mm256_movemask_pd(_mm256_cmp_pd(cd, lim, _CMP_LE_OQ))) { *done = j + 4; return 1; }
        }
        *done = j;
        return 0;
    }
    /* 4 pairs: direction atan2(dy, dx) into dx, asin(s) (4.0 when s >= 0.99) into s */
    __attribute__((target("avx2")))
    static void xd_refcam_bounds4(const double *dy, double *dx, double *s) {
        const __m256d vs = _mm256_loadu_pd(s);
        const __m256d near = _mm256_cmp_pd(vs, _mm256_set1_pd(0.99), _CMP_GE_OQ);
        const __m256d safe = _mm256_blendv_pd(vs, _mm256_setzero_pd(), near);
        _mm256_storeu_pd(dx, xd_atan2_4(_mm256_loadu_pd(dy), _mm256_loadu_pd(dx)));
        _mm256_storeu_pd(s, _mm256_blendv_pd(xd_asin_4(safe), _mm256_set1_pd(4.0), near));
    }
    #endif
    /* This step's squared distances (the reference's expression) and, for the pairs within
       range, the bounds' direction and half-width (our kernels: within 3e-13 rad). */
    static void xd_refcam_pairs(XdRefCam *c) {
        const int n = c->n;
        int np = 0;
        for (int i = 0; i < n; i++) {
            c->pd2[i * n + i] = INFINITY;
            for (int j = i + 1; j < n; j++) {
                const double dx = c->x[i] - c->x[j], dy = c->y[i] - c->y[j];
                const double D = dx * dx + dy * dy;
                c->pd2[i * n + j] = c->pd2[j * n + i] = D;
                unsigned char *ok = c->pb_ok + i * n + j;
                if (!(D < c->range2)) { *ok = 0; continue; }
                if (*ok && !((c->chg[i] | c->chg[j]) & 1)) continue;   /* bounds kept */
                *ok = 1;
                {
                    c->pi_[np] = i; c->pj_[np] = j;
                    c->pdx[np] = -dx; c->pdy[np] = -dy;      /* i -> j */
                    c->ps[np] = 85.0 / sqrt(D);
                    np++;
                }
            }
        }
        int k = 0;
    #if XD_VTRIG
        if (c->vec) {
            for (; k + 4 <= np; k += 4) {
                xd_refcam_bounds4(c->pdy + k, c->pdx + k, c->ps + k);
            }
        }
    #endif
        for (; k < np; k++) {
            const double s = c->ps[k];
            c->pdx[k] = xd_fast_atan2(c->pdy[k], c->pdx[k]);
            c->ps[k] = s < 0.99 ? xd_fast_asin(s) : 4.0;
        }
        for (k = 0; k < np; k++) {
            const int i = c->pi_[k], j = c->pj_[k];
            double th = c->pdx[k];                      /* in [-pi, pi] */
            double rev = th + M_PI;
            if (th < 0.0) th += XD_RC_TWO_PI;
            if (rev >= XD_RC_TWO_PI) rev -= XD_RC_TWO_PI;
            c->pth[i * n + j] = th;
            c->pth[j * n + i] = rev;
            c->pal[i * n + j] = c->pal[j * n + i] = c->ps[k];
        }
    }
    /* The four camera inputs of observer o: right red, right blue, left red, left blue. */
    static void xd_refcam_observe(XdRefCam *c, int o, double *out) {
        const int n = c->n;
        const double ho = c->h[o], S = c->S;
        const double *D2 = c->pd2 + o * n;
        /* the targets within range, nearest first; ties: the higher index first (the order
           the reference's insertion in index order gives).  Few targets at the previous
           sensing (or nothing kept from it, c->reuse = 0): that insertion.  More: sorted
           from this observer's order at its previous sensing (robots move little in a step:
           nearly sorted already, about one comparison per target), the robots that came
           into range appended; a sort gives the same order from any start. */
        int nt = 0;
        int *prev = c->ord + o * n;
        if (n <= XD_RC_FEW || !c->reuse || c->nord[o] <= XD_RC_FEW) {
            for (int q = 0; q < n; q++) {
                const double D = D2[q];
                if (!(D < c->range2)) continue;
                int m = 0;
                while (m < nt && c->td[m] < D) m++;
                for (int j = nt; j > m; j--) { c->tg[j] = c->tg[j - 1]; c->td[j] = c->td[j - 1]; }
                c->tg[m] = q;
                c->td[m] = D;
                nt++;
            }
        } else {
            for (int k = 0; k < c->nord[o]; k++) {
                const int q = prev[k];
                if (D2[q] < c->range2) { c->tg[nt++] = q; c->inl[q] = 1; }
            }
            for (int q = 0; q < n; q++) {
                if (D2[q] < c->range2 && !c->inl[q]) c->tg[nt++] = q;
            }
            for (int k = 0; k < nt; k++) c->inl[c->tg[k]] = 0;
            for (int k = 1; k < nt; k++) {
                const int q = c->tg[k];
                const double D = D2[q];
                int m = k;
                while (m > 0 && (D < D2[c->tg[m - 1]]
                                 || (D == D2[c->tg[m - 1]] && q > c->tg[m - 1]))) {
                    c->tg[m] = c->tg[m - 1];
                    m--;
                }
                c->tg[m] = q;
            }
        }
        if (n > XD_RC_FEW) {                   /* this order for the next sensing */
            for (int k = 0; k < nt; k++) prev[k] = c->tg[k];
            c->nord[o] = nt;
        }
        out[0] = out[1] = out[2] = out[3] = 0.0;
        if (nt == 0) return;
        c->n_targets += nt;
        /* bounds, then the targets that can change the output (latest first) */
        for (int m = 0; m < nt; m++) {
            const int t = c->tg[m];
            const double th = c->pth[o * n + t], al = c->pal[o * n + t] + XD_RC_MARGIN;
            double w = 4.0;                    /* (nearly) overlapping: the whole circle */
            if (al < 2.0) {
                const int wraps = th - al <= XD_RC_MARGIN || th + al >= XD_RC_TWO_PI - XD_RC_MARGIN;
                w = wraps ? 3.0 * al + XD_RC_MARGIN : al + XD_RC_MARGIN;
            }
            c->tth[m] = th;
            c->tw[m] = w;
        }
        int nm = 0;
        for (int m = nt - 1; m >= 0; m--) {
            const int t = c->tg[m];
            int hit = (c->red[t] || c->blue[t])
                      && xd_rc_cdist(c->tth[m], ho) <= c->tw[m] + S + XD_RC_MARGIN;
            int j = 0;
    #if XD_VTRIG
            if (!hit && c->vec && nm >= XD_RC_SCAN)
                hit = xd_rc_meets4(c->mth, c->mw, nm, c->tth[m], c->tw[m], &j);
    #endif
            for (; !hit && j < nm; j++)
                hit = xd_rc_cdist(c->tth[m], c->mth[j]) <= c->tw[m] + c->mw[j] + XD_RC_MARGIN;
            c->keep[m] = (unsigned char)hit;
            if (hit) { c->mth[nm] = c->tth[m]; c->mw[nm] = c->tw[m]; nm++; }
        }
        if (nm == 0) return;
        c->n_kept += nm;
        /* the kept targets' spans, in list order */
        int len = 0;
        for (int m = 0; m < nt; m++) {
            if (!c->keep[m]) continue;
            const int t = c->tg[m];
            double a[4];
            xd_rc_angles(c, o, t, a);
            const double As = a[0], Ae = a[0] + xd_rc_delta(a[0], a[1]);
            const double Bs = a[2] - xd_rc_delta(a[1], a[2]), Be = a[2];
            const int red = c->red[t] ? 1 : 0, blue = c->blue[t] ? 2 : 0;
            if (a[3] == 0.0) {
                xd_rc_span(c, &len, red, As, Ae);
                xd_rc_span(c, &len, blue, Bs, Be);
            } else {
                xd_rc_span(c, &len, red, Bs, Be);
                xd_rc_span(c, &len, blue, As, Ae);
            }
        }
        /* the walk: sector bounds recomputed for every span; parts beyond a bound appended */
        for (int k = 0; k < len; k++) {
            const int code = c->sc[k];
            if (code == 0) continue;
            const int col = code - 1;
            const double s = c->sl[k], e = c->su[k];
            double lo = ho - S, hi = lo + S, xhi = 0.0;
            int xq = -1;
            for (int pass = 0; pass < 3; pass++) {
                int q = pass;
                double tlo = lo, thi = hi;
                if (pass < 2) {
                    if (lo < 0.0) { lo += XD_RC_TWO_PI; hi += XD_RC_TWO_PI; }
                    if (hi > XD_RC_TWO_PI) { xhi = hi - XD_RC_TWO_PI; xq = pass; }
                    tlo = lo; thi = hi;
                    lo += S; hi += S;
                } else {
                    if (xq < 0) break;
                    q = xq; tlo = 0.0; thi = xhi;
                }
                if (tlo <= s && s < thi) {
                    if (tlo <= e && e < thi) {
                        out[2 * q + col] += e - s;
                    } else if (e >= tlo) {
                        out[2 * q + col] += thi - s;
                        if (len < c->cap) {
                            c->sc[len] = (signed char)code;
                            c->sl[len] = thi;
                            c->su[len] = e;
                            len++;
                        }
                    }
                }
            }
        }
        for (int q = 0; q < 4; q++) out[q] = (double)(float)out[q];
    }
    """
    ctypedef struct XdHeadingTrig:
        double* key_m
        double* c_m
        double* s_m
        double* key_p
        double* c_p
        double* s_p
        double* key_0
        double* c_0
        double* s_0
        double* key_nm
        double* c_nm
        double* s_nm
        double* key_np
        double* c_np
        double* s_np
    ctypedef struct XdRefCam:
        int n
        const double* x
        const double* y
        const double* h
        const unsigned char* red
        const unsigned char* blue
        double S
        double range2
        XdHeadingTrig* ht
        double* pd2
        double* pth
        double* pal
        int* pi_
        int* pj_
        double* pdx
        double* pdy
        double* ps
        int vec
        double* pk
        double* pa
        int* tg
        double* td
        int* ord
        int* nord
        unsigned char* inl
        double* tth
        double* tw
        unsigned char* keep
        double* mth
        double* mw
        int cap
        signed char* sc
        double* sl
        double* su
        long long n_targets
        long long n_kept
        long long n_exact
        double* pd2_prev
        double* snap
        unsigned char* chg
        unsigned char* pb_ok
        unsigned char* cam_ok
        unsigned char* ir_ok
        long long n_reused
        int reuse
    void ht_minus "xd_ht_minus" (XdHeadingTrig* t, int i, double h, double* c,
                                 double* s) noexcept nogil
    void ht_plus "xd_ht_plus" (XdHeadingTrig* t, int i, double h, double* c,
                               double* s) noexcept nogil
    void ht_zero "xd_ht_zero" (XdHeadingTrig* t, int i, double h, double* c,
                               double* s) noexcept nogil
    void ht_next_minus "xd_ht_next_minus" (XdHeadingTrig* t, int i, double hn, double* c,
                                           double* s) noexcept nogil
    void ht_next_plus "xd_ht_next_plus" (XdHeadingTrig* t, int i, double hn, double* c,
                                         double* s) noexcept nogil
    void ht_keep_minus "xd_ht_keep_minus" (XdHeadingTrig* t, int i, double h, double c,
                                           double s) noexcept nogil
    void ht_keep_plus "xd_ht_keep_plus" (XdHeadingTrig* t, int i, double h, double c,
                                         double s) noexcept nogil
    void refcam_pairs "xd_refcam_pairs" (XdRefCam* c) noexcept nogil
    void refcam_invalidate "xd_refcam_invalidate" (XdRefCam* c) noexcept nogil
    void refcam_changes "xd_refcam_changes" (XdRefCam* c) noexcept nogil
    bint refcam_unchanged "xd_refcam_unchanged" (const XdRefCam* c, int o,
                                                 const unsigned char* ok, double reach2,
                                                 unsigned char mask) noexcept nogil
    void refcam_observe "xd_refcam_observe" (XdRefCam* c, int o, double* out) noexcept nogil
