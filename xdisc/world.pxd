# cython: language_level=3
"""The MarXbot world shared by swarm aggregation and swarm foraging (C-level, header-only).

Units: millimetres, radians, steps of 0.1 s.  Square arena ``[0, W]^2`` with thin walls, one
circular nest, ``n`` MarXbots (radius 85 mm, axle 104 mm, 500 mm/s).  One step: every robot
in index order maps its action to wheel displacements, moves along the exact arc, and undoes
the whole move if it then touches a wall or a robot (earlier robots at their new, later ones
at their old positions); the task bookkeeping follows each move; then every robot is sensed.

Two modes share this world (``World.reference``): the reference simulator's rules, bugs
included, in its order of floating-point operations and with the C library's trigonometry
(``simulation = reference``), and the corrected rules (``corrected``); each step, sensor and
placement rule below switches between them.  ``xdisc/README.md`` lists the differences.
"""

from libc.math cimport M_PI, atan2, fabs, floor, sqrt
from libc.stdint cimport uint64_t

from xdisc.camera cimport cam_in_view, cam_robot, cam_trig
from xdisc.fastmath cimport fast_atan2
from xdisc.infrared cimport (
    IR_ROBOT_REACH, IR_UNITS, IR_WALL_REACH, IRTables, ir_add_double, ir_add_single, ir_bin_any,
    ir_bin_of, ir_entry, ir_robot_row, ir_wall_row,
)
from xdisc.refcamera cimport (
    XdHeadingTrig, XdRefCam, ht_keep_minus, ht_keep_plus, ht_minus, ht_next_minus, ht_next_plus,
    ht_plus, ht_zero,
    refcam_changes, refcam_invalidate, refcam_observe, refcam_pairs, refcam_unchanged,
)
from xdisc.rng cimport rng_range, rng_seed, rng_uniform, taus_seed, taus_uniform
from xdisc.sincos cimport sincos1, sincos_n

cdef enum:
    TASK_AGGREGATION = 0
    TASK_FORAGING = 1
    FOOD_GRID = 20
    BATTERY_FULL = 100              # ticks of 0.01
    PLACE_ATTEMPTS = 100000         # aggregation: attempts per robot before giving up
    FORAGE_ATTEMPTS = 200           # foraging: attempts before the start disc grows
    REF_FORAGE_ATTEMPTS = 100       # reference foraging: the last draw is kept after these

cdef extern from *:
    """
    #define XD_ROBOT_RADIUS 85.0          /* mm */
    #define XD_AXLE 104.0                 /* mm between the wheels */
    #define XD_MAX_STEP 50.0              /* mm per step: 500 mm/s * 0.1 s */
    #define XD_STRAIGHT_EPS 1e-5
    #define XD_AGG_NEST_MARGIN 200.0      /* nest rim to walls */
    #define XD_AGG_ROBOT_MARGIN 200.0     /* robot centres to walls at the start */
    #define XD_AGG_ROBOT_NEST_DIST 500.0  /* robot centres to the nest centre at the start */
    #define XD_AGG_ROBOT_DIST 200.0       /* between robot centres at the start */
    #define XD_FORAGE_NEST_RADIUS 400.0
    #define XD_FORAGE_NEST_MARGIN 1000.0  /* nest centre to walls */
    #define XD_FORAGE_ROBOT_DIST 175.0    /* 2R + 5 between robot centres at the start */
    #define XD_NO_ANGLE 1e9               /* bearing not computed */
    #define XD_REF_SPEED 500.0            /* reference: mm/s, times the step of 0.1 s */
    #define XD_REF_STEP 0.1
    #define XD_REF_FORAGE_SPREAD 500.0    /* robots start within +-500 mm of the nest centre */
    #define XD_REF_DRAIN 0.01             /* energy per step */
    #define XD_IR_BIN_MARGIN 1e-7         /* bins: our atan2 decides unless this close to an edge */
    #define XD_REF_TOUCH_LO 28899.99      /* (2R)^2 - 0.01: below it sqrt(d2) < 2R - 2.9e-5 */
    """
    const double ROBOT_RADIUS "XD_ROBOT_RADIUS"
    const double AXLE "XD_AXLE"
    const double MAX_STEP "XD_MAX_STEP"
    const double STRAIGHT_EPS "XD_STRAIGHT_EPS"
    const double AGG_NEST_MARGIN "XD_AGG_NEST_MARGIN"
    const double AGG_ROBOT_MARGIN "XD_AGG_ROBOT_MARGIN"
    const double AGG_ROBOT_NEST_DIST "XD_AGG_ROBOT_NEST_DIST"
    const double AGG_ROBOT_DIST "XD_AGG_ROBOT_DIST"
    const double FORAGE_NEST_RADIUS "XD_FORAGE_NEST_RADIUS"
    const double FORAGE_NEST_MARGIN "XD_FORAGE_NEST_MARGIN"
    const double FORAGE_ROBOT_DIST "XD_FORAGE_ROBOT_DIST"
    const double NO_ANGLE "XD_NO_ANGLE"
    const double REF_SPEED "XD_REF_SPEED"
    const double REF_STEP "XD_REF_STEP"
    const double REF_FORAGE_SPREAD "XD_REF_FORAGE_SPREAD"
    const double REF_DRAIN "XD_REF_DRAIN"
    const double IR_BIN_MARGIN "XD_IR_BIN_MARGIN"
    const double REF_TOUCH_LO "XD_REF_TOUCH_LO"


cdef extern from *:
    """
    /* Whether robot i overlaps another: the squared distances of 8 robots at a time
       (AVX-512F; the same mul, mul, add as the scalar loop, so the same decisions) */
    #if defined(__GNUC__) && defined(__x86_64__)
    #include <immintrin.h>
    #define XD_VOVERLAP 1
    __attribute__((target("avx512f")))
    static int xd_any_overlap8(const double *x, const double *y, int n, int i, double xi,
                               double yi, double lim) {
        const __m512d vx = _mm512_set1_pd(xi), vy = _mm512_set1_pd(yi);
        const __m512d vl = _mm512_set1_pd(lim);
        const __m512i lane = _mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0);
        for (int j = 0; j < n; j += 8) {
            const __m512i jj = _mm512_add_epi64(lane, _mm512_set1_epi64(j));
            const __mmask8 m = _mm512_cmplt_epi64_mask(jj, _mm512_set1_epi64(n))
                               & _mm512_cmpneq_epi64_mask(jj, _mm512_set1_epi64(i));
            const __m512d dx = _mm512_sub_pd(_mm512_maskz_loadu_pd(m, x + j), vx);
            const __m512d dy = _mm512_sub_pd(_mm512_maskz_loadu_pd(m, y + j), vy);
            const __m512d d2 = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy));
            if (_mm512_mask_cmp_pd_mask(m, d2, vl, _CMP_LT_OQ)) return 1;
        }
        return 0;
    }
    /* The camera candidates of one robot among its c neighbours (world.pxd sense_all):
       those within camera range whose disc meets the field of view, in neighbour order,
       with their position in the observer's frame, squared distance and bearing relative to
       its heading.  8 neighbours at a time (AVX-512F) with the scalar loop's operations
       (mul, mul, add; the in-view test of xd_cam_in_view lane by lane), so the same values
       and decisions; the kept lanes are compressed into the outputs.  Returns their count. */
    __attribute__((target("avx512f")))
    static int xd_cam_gather8(int c, const int *idx, const double *d2_, const double *dx_,
                              const double *dy_, const double *ang_, double th, double ch,
                              double sh, double cam2, double radius, double cos_half,
                              double sin_half, int *oidx, double *od2, double *olx,
                              double *oly, double *obear) {
        const __m512d absm = _mm512_castsi512_pd(_mm512_set1_epi64(0x7fffffffffffffffLL));
        const __m512d sgn = _mm512_castsi512_pd(_mm512_set1_epi64((long long)0x8000000000000000ULL));
        const __m512d vch = _mm512_set1_pd(ch), vsh = _mm512_set1_pd(sh);
        const __m512d vc = _mm512_set1_pd(cos_half), vs = _mm512_set1_pd(sin_half);
        const __m512d vr = _mm512_set1_pd(radius), vth = _mm512_set1_pd(th);
        const __m512d vr4 = _mm512_set1_pd(4.0 * radius * radius), vcam = _mm512_set1_pd(cam2);
        const __m512d zero = _mm512_setzero_pd();
        int nc = 0;
        for (int k = 0; k < c; k += 8) {
            const __mmask8 live = c - k >= 8 ? 0xff : (__mmask8)((1u << (c - k)) - 1);
            const __m512d dx = _mm512_maskz_loadu_pd(live, dx_ + k);
            const __m512d dy = _mm512_maskz_loadu_pd(live, dy_ + k);
            const __m512d d2 = _mm512_maskz_loadu_pd(live, d2_ + k);
            const __m512d lx = _mm512_add_pd(_mm512_mul_pd(dx, vch), _mm512_mul_pd(dy, vsh));
            const __m512d ly = _mm512_add_pd(
                _mm512_mul_pd(_mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(dx),
                                                                   _mm512_castpd_si512(sgn))), vsh),
                _mm512_mul_pd(dy, vch));
            const __m512d aly = _mm512_castsi512_pd(_mm512_and_si512(_mm512_castpd_si512(ly),
                                                                     _mm512_castpd_si512(absm)));
            const __m512d along = _mm512_add_pd(_mm512_mul_pd(lx, vc), _mm512_mul_pd(aly, vs));
            const __m512d across = _mm512_sub_pd(_mm512_mul_pd(aly, vc), _mm512_mul_pd(lx, vs));
            const __mmask8 ahead = _mm512_cmp_pd_mask(along, zero, _CMP_GE_OQ);
            const __mmask8 apex = _mm512_cmp_pd_mask(d2, vr4, _CMP_LT_OQ)
                                  & _mm512_cmp_pd_mask(_mm512_sqrt_pd(d2), vr, _CMP_LT_OQ);
            const __mmask8 inside = _mm512_cmp_pd_mask(_mm512_mul_pd(lx, vs),
                                                       _mm512_mul_pd(aly, vc), _CMP_GE_OQ);
            const __mmask8 keep = live & _mm512_cmp_pd_mask(d2, vcam, _CMP_LT_OQ)
                & (inside | (ahead & _mm512_cmp_pd_mask(across, vr, _CMP_LT_OQ))
                   | ((__mmask8)~ahead & apex));
            if (!keep) continue;
            _mm512_mask_compressstoreu_pd(olx + nc, keep, lx);
            _mm512_mask_compressstoreu_pd(oly + nc, keep, ly);
            _mm512_mask_compressstoreu_pd(od2 + nc, keep, d2);
            _mm512_mask_compressstoreu_pd(obear + nc, keep, _mm512_sub_pd(
                _mm512_maskz_loadu_pd(live, ang_ + k), vth));
            _mm512_mask_compressstoreu_epi32(oidx + nc, (__mmask16)keep,
                                             _mm512_maskz_loadu_epi32((__mmask16)live, idx + k));
            nc += __builtin_popcount((unsigned)keep);
        }
        return nc;
    }
    #endif
    #if defined(__GNUC__) && defined(__x86_64__)
    /* The reference's robot-robot test of robot i at (xi, yi) (world.pxd ref_collides), 4
       robots at a time (AVX2): the squared distances with the scalar loop's operations
       (sub, mul, mul, add: the same values), the lanes below (2R)^2 then decided one by one
       by the scalar rule. */
    __attribute__((target("avx2")))
    static int xd_ref_touch4(const double *x, const double *y, int n, int i, double xi,
                             double yi, double touch, double lo, double diam) {
        const __m256d vx = _mm256_set1_pd(xi), vy = _mm256_set1_pd(yi);
        const __m256d vt = _mm256_set1_pd(touch);
        int j = 0;
        for (; j + 4 <= n; j += 4) {
            const __m256d dx = _mm256_sub_pd(vx, _mm256_loadu_pd(x + j));
            const __m256d dy = _mm256_sub_pd(vy, _mm256_loadu_pd(y + j));
            const __m256d d2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
            int m = _mm256_movemask_pd(_mm256_cmp_pd(d2, vt, _CMP_LT_OQ));
            if (i >= j && i < j + 4) m &= ~(1 << (i - j));
            if (m) {
                double v[4];
                _mm256_storeu_pd(v, d2);
                for (int k = 0; k < 4; k++)
                    if (((m >> k) & 1) && (v[k] < lo || sqrt(v[k]) - diam < 0.0)) return 1;
            }
        }
        for (; j < n; j++) {
            if (j == i) continue;
            const double dx = xi - x[j], dy = yi - y[j];
            const double d2 = dx * dx + dy * dy;
            if (d2 < touch && (d2 < lo || sqrt(d2) - diam < 0.0)) return 1;
        }
        return 0;
    }
    #else
    static int xd_ref_touch4(const double *x, const double *y, int n, int i, double xi,
                             double yi, double touch, double lo, double diam) { return 0; }
    #endif
    #if !(defined(__GNUC__) && defined(__x86_64__))
    #define XD_VOVERLAP 0
    static int xd_cam_gather8(int c, const int *idx, const double *d2_, const double *dx_,
                              const double *dy_, const double *ang_, double th, double ch,
                              double sh, double cam2, double radius, double cos_half,
                              double sin_half, int *oidx, double *od2, double *olx,
                              double *oly, double *obear) { return 0; }
    static int xd_any_overlap8(const double *x, const double *y, int n, int i, double xi,
                               double yi, double lim) { return 0; }
    #endif
    """
    const int VOVERLAP "XD_VOVERLAP"
    bint any_overlap8 "xd_any_overlap8" (const double* x, const double* y, int n, int i,
                                         double xi, double yi, double lim) noexcept nogil
    bint ref_touch4 "xd_ref_touch4" (const double* x, const double* y, int n, int i,
                                     double xi, double yi, double touch, double lo,
                                     double diam) noexcept nogil
    int cam_gather8 "xd_cam_gather8" (int c, const int* idx, const double* d2,
                                       const double* dx, const double* dy, const double* ang,
                                       double th, double ch, double sh, double cam2,
                                       double radius, double cos_half, double sin_half,
                                       int* oidx, double* od2, double* olx, double* oly,
                                       double* obear) noexcept nogil


cdef struct World:
    int task
    int reference                   # 1: the reference simulator's rules, 0: corrected
    int n
    int ninputs
    int maxsteps
    int step
    double arena
    double fov_half
    double cam_scale                # camera outputs: radians covered times this
    double sector                   # reference: the camera's sector, pi / (360 / fov)
    double cos_half, sin_half
    double cam_range
    double nest_bonus
    double kdist
    double nest_x, nest_y, nest_r
    double* x
    double* y
    double* th
    double* cth                     # cos and sin of the headings, refreshed by sense_all
    double* sth
    unsigned char* red
    unsigned char* blue
    unsigned char* in_nest
    int* battery                    # corrected: ticks of 0.01
    double* energy                  # reference: the battery as it stores it
    double* act                     # reference: (n, 4) the action buffer (single precision)
    int* carried
    int* delivered                  # per robot, this episode
    unsigned char* food             # FOOD_GRID^2 cells, 1 = item present
    double* obs                     # (n, ninputs)
    int* nb_idx                     # (n, n) neighbours within sensing range
    double* nb_d2
    double* nb_dx                   # the neighbour's position minus the robot's
    double* nb_dy
    double* nb_ang                  # world bearing to the neighbour (IR range), else > 1e8
    int* nb_count
    int vec                         # 4 lanes (AVX2): camera trigonometry, headings' sin/cos
    int wide                        # 8 lanes (AVX-512F): overlap test, camera gathering
    int* cam_start                  # (n + 1,) robot i's camera candidates: cam_start[i]..[i+1]
    int* tmp_idx                    # (n,) one robot's camera candidates, unsorted
    double* tmp_d2
    double* tmp_lx
    double* tmp_ly
    double* tmp_bear
    int* cam_idx                    # (n * n,) camera candidates of every robot, nearest first
    double* cam_d                   # distances
    double* cam_lx                  # position in the observer's frame
    double* cam_ly
    double* cam_bear                # bearing relative to the heading if known, else > 1e8
    double* cam_fx                  # heading of the perceived robot in the observer's frame
    double* cam_fy
    double* cam_s                   # cam_trig outputs (see camera.pxd)
    double* cam_beta
    double* cam_alpha
    double* cam_ux
    double* cam_uy
    double* cam_cpsi
    double* cam_split
    double* occ_lo                  # (n + 1,) camera occluders
    double* occ_hi
    double* mv_th                   # (n,) plan_moves: each robot's heading after its move,
    double* mv_rc                   # turning radius term (the wheel step if straight),
    double* mv_c                    # cos and sin of the new heading,
    double* mv_s
    signed char* mv_turn            # 0 straight, 1 turning left, -1 turning right
    uint64_t rng[4]
    IRTables ir
    XdHeadingTrig ht                # reference: the C library's sin/cos of the headings
    XdRefCam rc                     # reference: the camera


cdef inline double clip_action(double a) noexcept nogil:
    if a != a:
        return 0.0
    if a > 1.0:
        return 1.0
    if a < -1.0:
        return -1.0
    return a


cdef inline double wrap_angle(double a) noexcept nogil:
    """Into [0, 2 pi) (one correction suffices: a turn is below 1 rad)."""
    if a >= 2.0 * M_PI:
        a -= 2.0 * M_PI
    elif a < 0.0:
        a += 2.0 * M_PI
    return a


cdef inline void wheel_steps(double speed, double turn, double* left,
                             double* right) noexcept nogil:
    """Speed-and-turn mapping: actions in [-1, 1] -> wheel displacements (mm per step)."""
    cdef double v = (clip_action(speed) + 1.0) * 0.5 * MAX_STEP
    cdef double u = (clip_action(turn) + 1.0) * 0.5
    if u < 0.5:
        left[0] = v * (1.0 - 4.0 * (0.5 - u))
        right[0] = v
    else:
        left[0] = v
        right[0] = v * (1.0 - 4.0 * (u - 0.5))


cdef inline void plan_moves(World* w, const double* actions) noexcept nogil:
    """Every robot's differential-drive move along the exact arc, as if it were alone.

    A robot's move depends only on its own pose and action (collisions are tested after, in
    robot order), so the new headings' cos/sin are computed for all robots in one pass
    (``sincos_n``, 4 lanes where available).  Straight moves keep the cached cos/sin.
    """
    cdef int i
    cdef double left, right, wt
    for i in range(w.n):
        wheel_steps(actions[4 * i], actions[4 * i + 1], &left, &right)
        if fabs(left - right) < STRAIGHT_EPS:
            w.mv_turn[i] = 0
            w.mv_th[i] = w.th[i]
            w.mv_rc[i] = right
        elif left < right:
            wt = (right - left) / AXLE
            w.mv_turn[i] = 1
            w.mv_th[i] = w.th[i] + wt
            w.mv_rc[i] = left / wt + 0.5 * AXLE
        else:
            wt = (left - right) / AXLE
            w.mv_turn[i] = -1
            w.mv_th[i] = w.th[i] - wt
            w.mv_rc[i] = right / wt + 0.5 * AXLE
    sincos_n(w.n, w.mv_th, w.mv_s, w.mv_c, w.vec)


cdef inline void apply_move(World* w, int i) noexcept nogil:
    """Move robot i as planned by ``plan_moves`` (pose and cached cos/sin)."""
    cdef double rc = w.mv_rc[i], cn = w.mv_c[i], sn = w.mv_s[i]
    if w.mv_turn[i] == 0:
        w.x[i] += rc * w.cth[i]
        w.y[i] += rc * w.sth[i]
        return
    if w.mv_turn[i] > 0:
        w.x[i] += rc * (sn - w.sth[i])
        w.y[i] -= rc * (cn - w.cth[i])
    else:
        w.x[i] -= rc * (sn - w.sth[i])
        w.y[i] += rc * (cn - w.cth[i])
    w.th[i] = wrap_angle(w.mv_th[i])
    w.cth[i] = cn
    w.sth[i] = sn


cdef inline void refresh_trig(World* w) noexcept nogil:
    """Recompute the cached cos/sin of every heading (after placing robots)."""
    sincos_n(w.n, w.th, w.sth, w.cth, w.vec)


cdef inline bint collides(const World* w, int i) noexcept nogil:
    """Robot i touches a wall (gap <= 0) or overlaps another robot (centres < 2R)."""
    cdef double xi = w.x[i], yi = w.y[i], dx, dy
    cdef double lim = 4.0 * ROBOT_RADIUS * ROBOT_RADIUS
    if xi <= ROBOT_RADIUS or yi <= ROBOT_RADIUS:
        return True
    if xi >= w.arena - ROBOT_RADIUS or yi >= w.arena - ROBOT_RADIUS:
        return True
    if VOVERLAP and w.wide:
        return any_overlap8(w.x, w.y, w.n, i, xi, yi, lim)
    cdef int j
    for j in range(w.n):
        if j != i:
            dx = w.x[j] - xi
            dy = w.y[j] - yi
            if dx * dx + dy * dy < lim:
                return True
    return False


cdef inline void ref_move(World* w, int i) noexcept nogil:
    """The reference's move of robot i: its wheel mapping and arc, in its order of operations
    and with the C library's sin/cos; undone (heading restored, the same dx, dy taken back,
    which can leave a round-off residual) if it then touches a wall or a robot."""
    cdef double a0 = w.act[4 * i], a1 = w.act[4 * i + 1]
    cdef double v = (a0 + 1.0) / 2.0 * REF_SPEED * REF_STEP
    cdef double u = (a1 + 1.0) / 2.0
    cdef double left, right, h = w.th[i], hn, om, c, dx, dy
    cdef double c0, s0, c1, s1
    cdef bint turning = True
    if u < 0.5:
        left = v * (1.0 - 4.0 * (0.5 - u))
        right = v
    else:
        left = v
        right = v * (1.0 - 4.0 * (u - 0.5))
    if fabs(left - right) < STRAIGHT_EPS:
        turning = False
        ht_zero(&w.ht, i, h, &c0, &s0)
        dx = right * c0
        dy = right * s0
        hn = h
    else:
        om = fabs(right - left) / AXLE
        if left < right:
            hn = h + om
            c = left / om + AXLE / 2.0
            ht_minus(&w.ht, i, h, &c0, &s0)
            ht_next_minus(&w.ht, i, hn, &c1, &s1)
        else:
            hn = h - om
            c = right / om + AXLE / 2.0
            ht_plus(&w.ht, i, h, &c0, &s0)
            ht_next_plus(&w.ht, i, hn, &c1, &s1)
        dx = c * (c1 - c0)
        dy = c * (s1 - s0)
    w.x[i] += dx
    w.y[i] += dy
    cdef double hw = hn
    if hw >= 2.0 * M_PI:
        hw -= 2.0 * M_PI
    elif hw < 0.0:
        hw += 2.0 * M_PI
    w.th[i] = hw
    if ref_collides(w, i):
        w.th[i] = h
        w.x[i] -= dx
        w.y[i] -= dy
    elif turning and hw == hn:          # keep the new heading's values for the next move
        if left < right:
            ht_keep_minus(&w.ht, i, hn, c1, s1)
        else:
            ht_keep_plus(&w.ht, i, hn, c1, s1)


cdef inline bint ref_collides(const World* w, int i) noexcept nogil:
    """The reference's test: a wall gap <= 0, or a centre distance - 2R < 0 to any robot at
    its stored position.

    ``sqrt(d2) - 2R < 0`` holds exactly when the correctly rounded root is below 2R: never
    for d2 >= (2R)^2, always for d2 below REF_TOUCH_LO (whose root is 2.9e-5 mm short of 2R,
    far more than half an ulp); only in between is the root taken, so the decisions are the
    reference's.  4 robots at a time where AVX2 is usable (``xd_ref_touch4``, the same
    decisions)."""
    cdef double xi = w.x[i], yi = w.y[i], dx, dy, d2
    cdef double touch = 4.0 * ROBOT_RADIUS * ROBOT_RADIUS
    if xi - ROBOT_RADIUS <= 0.0 or w.arena - xi - ROBOT_RADIUS <= 0.0:
        return True
    if yi - ROBOT_RADIUS <= 0.0 or w.arena - yi - ROBOT_RADIUS <= 0.0:
        return True
    if w.vec:
        return ref_touch4(w.x, w.y, w.n, i, xi, yi, touch, REF_TOUCH_LO, 2.0 * ROBOT_RADIUS)
    cdef int j
    for j in range(w.n):
        if j != i:
            dx = xi - w.x[j]
            dy = yi - w.y[j]
            d2 = dx * dx + dy * dy
            if d2 < touch and (d2 < REF_TOUCH_LO or sqrt(d2) - 2.0 * ROBOT_RADIUS < 0.0):
                return True
    return False


cdef inline double centre_distance(double x1, double y1, double x2, double y2) noexcept nogil:
    cdef double dx = x1 - x2, dy = y1 - y2
    return sqrt(dx * dx + dy * dy)


cdef inline bint in_nest(const World* w, double x, double y) noexcept nogil:
    cdef double dx = x - w.nest_x, dy = y - w.nest_y
    return dx * dx + dy * dy < w.nest_r * w.nest_r


cdef inline double nearest_robot_d2(const World* w, int count, double x, double y) noexcept nogil:
    cdef double best = 1e300, dx, dy, d2
    cdef int j
    for j in range(count):
        dx = w.x[j] - x
        dy = w.y[j] - y
        d2 = dx * dx + dy * dy
        if d2 < best:
            best = d2
    return best


cdef inline int place_aggregation(World* w) noexcept nogil:
    """Nest anywhere 200 mm from the walls; robots outside it, apart.  -1 if impossible."""
    cdef double lo = w.nest_r + AGG_NEST_MARGIN, hi = w.arena - w.nest_r - AGG_NEST_MARGIN
    if lo < hi:
        w.nest_x = rng_range(w.rng, lo, hi)
        w.nest_y = rng_range(w.rng, lo, hi)
    else:
        w.nest_x = 0.5 * w.arena
        w.nest_y = 0.5 * w.arena
    cdef int i, k
    cdef double x, y, th, dx, dy
    for i in range(w.n):
        for k in range(PLACE_ATTEMPTS):
            th = rng_range(w.rng, 0.0, 2.0 * M_PI)
            x = rng_range(w.rng, AGG_ROBOT_MARGIN, w.arena - AGG_ROBOT_MARGIN)
            y = rng_range(w.rng, AGG_ROBOT_MARGIN, w.arena - AGG_ROBOT_MARGIN)
            dx = x - w.nest_x
            dy = y - w.nest_y
            if dx * dx + dy * dy < AGG_ROBOT_NEST_DIST * AGG_ROBOT_NEST_DIST:
                continue
            if nearest_robot_d2(w, i, x, y) < AGG_ROBOT_DIST * AGG_ROBOT_DIST:
                continue
            break
        else:
            return -1
        w.x[i] = x
        w.y[i] = y
        w.th[i] = th
    return 0


cdef inline int place_foraging(World* w) noexcept nogil:
    """Nest of radius 400 at least 1 m from the walls; robots with centres inside it, apart.

    When a robot finds no free spot in FORAGE_ATTEMPTS draws, the start disc grows by one
    robot radius (only with large swarms), so robots never start overlapping.
    """
    w.nest_x = rng_range(w.rng, FORAGE_NEST_MARGIN, w.arena - FORAGE_NEST_MARGIN)
    w.nest_y = rng_range(w.rng, FORAGE_NEST_MARGIN, w.arena - FORAGE_NEST_MARGIN)
    cdef double disc = w.nest_r * 0.999999
    cdef int i, k, grow
    cdef double x, y, th, rad, ang, sa, ca, lim = ROBOT_RADIUS + 1.0
    for i in range(w.n):
        grow = 0
        while True:
            for k in range(FORAGE_ATTEMPTS):
                th = rng_range(w.rng, 0.0, 2.0 * M_PI)
                rad = disc * sqrt(rng_uniform(w.rng))
                ang = rng_range(w.rng, 0.0, 2.0 * M_PI)
                sincos1(ang, &sa, &ca)
                x = w.nest_x + rad * ca
                y = w.nest_y + rad * sa
                if x <= lim or y <= lim or x >= w.arena - lim or y >= w.arena - lim:
                    continue
                if nearest_robot_d2(w, i, x, y) < FORAGE_ROBOT_DIST * FORAGE_ROBOT_DIST:
                    continue
                break
            else:
                disc += ROBOT_RADIUS
                grow += 1
                if grow > 1000:
                    return -1
                continue
            break
        w.x[i] = x
        w.y[i] = y
        w.th[i] = th
    return 0


cdef inline double ref_flat(World* w, double a, double b) noexcept nogil:
    """A uniform draw in [a, b) from the reference's generator (taus2), formed as GSL's flat
    distribution forms it."""
    cdef double u = taus_uniform(w.rng)
    return a * (1.0 - u) + b * u


cdef inline int ref_place_aggregation(World* w) noexcept nogil:
    """The reference's placement: nest centre in [r + 200, W - (r + 200)]^2; each robot drawn
    again (heading, x, y) until it is >= 500 mm from the nest centre and >= 200 mm from every
    earlier robot (robots anywhere in [200, W - 200]^2)."""
    cdef double m = w.nest_r + AGG_NEST_MARGIN
    w.nest_x = ref_flat(w, m, w.arena - m)
    w.nest_y = ref_flat(w, m, w.arena - m)
    cdef int i, j, k
    cdef double x, y, th
    cdef bint ok
    for i in range(w.n):
        for k in range(PLACE_ATTEMPTS):
            th = ref_flat(w, 0.0, M_PI * 2.0)
            x = ref_flat(w, AGG_ROBOT_MARGIN, w.arena - AGG_ROBOT_MARGIN)
            y = ref_flat(w, AGG_ROBOT_MARGIN, w.arena - AGG_ROBOT_MARGIN)
            ok = centre_distance(x, y, w.nest_x, w.nest_y) >= AGG_ROBOT_NEST_DIST
            j = 0
            while ok and j < i:
                ok = centre_distance(x, y, w.x[j], w.y[j]) >= AGG_ROBOT_DIST
                j += 1
            if ok:
                break
        else:
            return -1
        w.x[i] = x
        w.y[i] = y
        w.th[i] = th
    return 0


cdef inline int ref_place_foraging(World* w) noexcept nogil:
    """The reference's placement: nest centre in [1000, W - 1000]^2; each robot drawn (heading,
    then x and y within +-500 mm of the nest centre) until the nearest earlier robot is
    >= 175 mm away, at most 100 times (the last draw is kept even if it overlaps)."""
    w.nest_x = ref_flat(w, FORAGE_NEST_MARGIN, w.arena - FORAGE_NEST_MARGIN)
    w.nest_y = ref_flat(w, FORAGE_NEST_MARGIN, w.arena - FORAGE_NEST_MARGIN)
    cdef int i, j, k
    cdef double x = 0.0, y = 0.0, th = 0.0, best
    for i in range(w.n):
        for k in range(REF_FORAGE_ATTEMPTS):
            th = ref_flat(w, 0.0, M_PI * 2.0)
            x = w.nest_x + ref_flat(w, -REF_FORAGE_SPREAD, REF_FORAGE_SPREAD)
            y = w.nest_y + ref_flat(w, -REF_FORAGE_SPREAD, REF_FORAGE_SPREAD)
            best = 1e300
            for j in range(i):
                best = min(best, centre_distance(x, y, w.x[j], w.y[j]))
            if best >= FORAGE_ROBOT_DIST:
                break
        w.x[i] = x
        w.y[i] = y
        w.th[i] = th
    return 0


cdef inline void ir_sense(World* w, int i, double* o) noexcept nogil:
    """Inputs 0-7 of robot i: the table entries of the walls (left, right, bottom, top) and
    of the robots within range (index order), summed (single precision in the reference)
    and clipped to 1.  Robots' bearings in the corrected mode come from the pair pass."""
    cdef float facc[8]
    cdef double dacc[8]
    cdef int u, j, k, c, row
    cdef double x = w.x[i], y = w.y[i], h = w.th[i], dist, gap, b, dx, dy, d2
    cdef double wall_dist[4]
    cdef double wall_dir[4]
    cdef uint64_t v
    cdef bint single = w.reference
    for u in range(IR_UNITS):
        facc[u] = 0.0
        dacc[u] = 0.0
    wall_dist[0] = x
    wall_dist[1] = w.arena - x
    wall_dist[2] = y
    wall_dist[3] = w.arena - y
    wall_dir[0] = M_PI
    wall_dir[1] = M_PI * 2.0
    wall_dir[2] = -(M_PI / 2.0) + M_PI * 2.0
    wall_dir[3] = M_PI / 2.0
    for k in range(4):
        dist = wall_dist[k]
        if dist < IR_WALL_REACH:
            b = wall_dir[k] - h
            if b < 0.0:
                b += M_PI * 2.0
            v = ir_entry(w.ir.wall, ir_wall_row(dist - ROBOT_RADIUS), ir_bin_of(b))
            if single:
                ir_add_single(v, w.ir.wall_values, facc)
            else:
                ir_add_double(v, w.ir.wall_values, dacc)
    cdef double reach2 = (2.0 * ROBOT_RADIUS + IR_ROBOT_REACH + 1e-6)
    reach2 = reach2 * reach2
    if single:
        for j in range(w.n):
            if not w.rc.pd2[i * w.n + j] < reach2:      # (itself: +inf)
                continue
            dx = w.x[j] - x
            dy = w.y[j] - y
            d2 = dx * dx + dy * dy
            gap = sqrt(d2) - 2.0 * ROBOT_RADIUS
            if gap < IR_ROBOT_REACH:
                row = ir_robot_row(gap)
                ir_add_single(ir_entry(w.ir.robot, row, ref_robot_bin(dx, dy, h)),
                              w.ir.robot_values, facc)
        for u in range(IR_UNITS):
            o[u] = facc[u] if facc[u] < 1.0 else 1.0
        return
    c = w.nb_count[i]
    for k in range(c):
        d2 = w.nb_d2[i * w.n + k]
        if d2 < reach2:
            gap = sqrt(d2) - 2.0 * ROBOT_RADIUS
            if gap < IR_ROBOT_REACH:
                v = ir_entry(w.ir.robot, ir_robot_row(gap),
                             ir_bin_any(w.nb_ang[i * w.n + k] - h))
                ir_add_double(v, w.ir.robot_values, dacc)
    for u in range(IR_UNITS):
        o[u] = dacc[u] if dacc[u] < 1.0 else 1.0


cdef inline int ref_robot_bin(double dx, double dy, double h) noexcept nogil:
    """The reference's bin of a robot at offset (dx, dy): its world direction in (0, 2 pi]
    minus the heading (+2 pi if negative).  Our atan2 (error < 3e-13 rad) decides the bin
    unless the bearing lies within 1e-7 of a bin edge; there the C library's does, as in the
    reference."""
    cdef double f = fast_atan2(dy, dx), b, q
    if f <= 0.0:
        f += M_PI * 2.0
    b = f - h
    if b < 0.0:
        b += M_PI * 2.0
    q = b * 180.0 / M_PI / 2.0
    if fabs(q - floor(q) - 0.5) > IR_BIN_MARGIN:
        return ir_bin_of(b)
    f = atan2(dy, dx)
    if f <= 0.0:
        f += M_PI * 2.0
    b = f - h
    if b < 0.0:
        b += M_PI * 2.0
    return ir_bin_of(b)


cdef inline void ref_sense_all(World* w) noexcept nogil:
    """The reference's observation of every robot: IR, its camera (radians, single precision;
    divided by the sector for camera fractions), ground, and for foraging the energy as it
    is stored (never clipped) and the bias.

    A robot's IR and camera inputs are functions of its own pose and of the robots within
    their reach (positions for the IR; positions, headings and LEDs for the camera): when
    none of these changed since the previous sensing (bit for bit, ``refcam_unchanged``),
    its inputs of then, still in the observation buffer (only sensing writes it), are kept
    instead of computed again -- the same values."""
    cdef int ni = w.ninputs, i, k
    cdef double* o
    cdef double ir_reach2 = (2.0 * ROBOT_RADIUS + IR_ROBOT_REACH + 1e-6)
    ir_reach2 = ir_reach2 * ir_reach2
    refcam_changes(&w.rc)
    refcam_pairs(&w.rc)
    for i in range(w.n):
        o = w.obs + i * ni
        if not refcam_unchanged(&w.rc, i, w.rc.ir_ok, ir_reach2, 1):
            ir_sense(w, i, o)
            w.rc.ir_ok[i] = 1
        if refcam_unchanged(&w.rc, i, w.rc.cam_ok, w.rc.range2, 7):
            w.rc.n_reused += 1
        else:
            refcam_observe(&w.rc, i, o + IR_UNITS)
            if w.cam_scale != 1.0:
                for k in range(IR_UNITS, IR_UNITS + 4):
                    o[k] = o[k] * w.cam_scale
            w.rc.cam_ok[i] = 1
        o[12] = 0.0
        w.in_nest[i] = centre_distance(w.x[i], w.y[i], w.nest_x, w.nest_y) < w.nest_r
        o[13] = 1.0 if w.in_nest[i] else 0.0
        if w.task == TASK_FORAGING:
            o[14] = <double>(<float>w.energy[i])
            o[15] = 1.0


cdef inline void sense_all(World* w) noexcept nogil:
    """Build the observation of every robot from the current poses and LED states.

    Corrected mode, three passes: pairs within sensing range; per robot the IR and the
    camera candidates (nearest first, in one flat list); the candidates' trigonometry for
    every robot at once (``cam_trig``, 4 lanes where available); per robot the camera's
    occlusion and sectors.  The reference mode: ``ref_sense_all``.
    """
    if w.reference:
        ref_sense_all(w)
        return
    cdef int n = w.n, ni = w.ninputs, i, j, k, m, c, q
    cdef double R = ROBOT_RADIUS
    cdef double ir_reach = 2.0 * R + IR_ROBOT_REACH
    cdef double reach = w.cam_range if w.cam_range > ir_reach else ir_reach
    cdef double reach2 = reach * reach, ir2 = ir_reach * ir_reach, cam2 = w.cam_range * w.cam_range
    cdef double dx, dy, d2, ch, sh, lx, ly, ang
    cdef double* o
    cdef int* idx
    cdef double* dd
    cdef double* aa
    cdef double* offx               # robot i's neighbours' offsets (nb_dx, nb_dy rows)
    cdef double* offy
    cdef int nocc, nc, cs, total = 0
    for i in range(n):
        w.nb_count[i] = 0
    for i in range(n):
        for j in range(i + 1, n):
            dx = w.x[j] - w.x[i]
            dy = w.y[j] - w.y[i]
            d2 = dx * dx + dy * dy
            if d2 < reach2:
                ang = fast_atan2(dy, dx) if d2 < ir2 else NO_ANGLE
                w.nb_idx[i * n + w.nb_count[i]] = j
                w.nb_d2[i * n + w.nb_count[i]] = d2
                w.nb_dx[i * n + w.nb_count[i]] = dx
                w.nb_dy[i * n + w.nb_count[i]] = dy
                w.nb_ang[i * n + w.nb_count[i]] = ang
                w.nb_count[i] += 1
                w.nb_idx[j * n + w.nb_count[j]] = i
                w.nb_d2[j * n + w.nb_count[j]] = d2
                w.nb_dx[j * n + w.nb_count[j]] = -dx      # exactly x[i] - x[j]
                w.nb_dy[j * n + w.nb_count[j]] = -dy
                w.nb_ang[j * n + w.nb_count[j]] = ang + M_PI if d2 < ir2 else NO_ANGLE
                w.nb_count[j] += 1
    for i in range(n):
        o = w.obs + i * ni
        for k in range(ni):
            o[k] = 0.0
        ir_sense(w, i, o)
        idx = w.nb_idx + i * n
        dd = w.nb_d2 + i * n
        aa = w.nb_ang + i * n
        offx = w.nb_dx + i * n
        offy = w.nb_dy + i * n
        c = w.nb_count[i]
        # camera candidates: the neighbours in range whose disc meets the field of view
        # (gathered without branches into the scratch arrays, 8 neighbours at a time on
        # AVX-512: cam_gather8), then nearest first: each
        # goes to its rank, ties in neighbour order (what a stable insertion sort gives)
        ch = w.cth[i]
        sh = w.sth[i]
        nc = 0
        if VOVERLAP and w.wide and c >= 4:       # (fewer: the loop is cheaper)
            nc = cam_gather8(c, idx, dd, offx, offy, aa, w.th[i], ch, sh,
                             cam2, R, w.cos_half, w.sin_half, w.tmp_idx, w.tmp_d2, w.tmp_lx,
                             w.tmp_ly, w.tmp_bear)
        else:
            for k in range(c):
                j = idx[k]
                dx = offx[k]
                dy = offy[k]
                lx = dx * ch + dy * sh
                ly = -dx * sh + dy * ch
                w.tmp_idx[nc] = j
                w.tmp_d2[nc] = dd[k]
                w.tmp_lx[nc] = lx
                w.tmp_ly[nc] = ly
                w.tmp_bear[nc] = aa[k] - w.th[i]
                nc += (dd[k] < cam2) & cam_in_view(lx, ly, dd[k], R, w.cos_half, w.sin_half)
        cs = total
        w.cam_start[i] = cs
        for k in range(nc):
            d2 = w.tmp_d2[k]
            m = cs
            for q in range(nc):
                m += (w.tmp_d2[q] < d2) | ((w.tmp_d2[q] == d2) & (q < k))
            j = w.tmp_idx[k]
            w.cam_idx[m] = j
            w.cam_d[m] = sqrt(d2)
            w.cam_lx[m] = w.tmp_lx[k]
            w.cam_ly[m] = w.tmp_ly[k]
            w.cam_bear[m] = w.tmp_bear[k]
            w.cam_fx[m] = w.cth[j] * ch + w.sth[j] * sh
            w.cam_fy[m] = w.sth[j] * ch - w.cth[j] * sh
        total = cs + nc
    w.cam_start[n] = total
    cam_trig(total, w.cam_lx, w.cam_ly, w.cam_d, w.cam_bear, w.cam_fx, w.cam_fy, R, w.cam_s,
             w.cam_beta, w.cam_alpha, w.cam_ux, w.cam_uy, w.cam_cpsi, w.cam_split, w.vec)
    for i in range(n):
        o = w.obs + i * ni
        nocc = 0
        for k in range(w.cam_start[i], w.cam_start[i + 1]):
            if nocc == 1 and w.occ_lo[0] <= -w.fov_half and w.occ_hi[0] >= w.fov_half:
                break                       # the whole field is covered by nearer robots
            j = w.cam_idx[k]
            nocc = cam_robot(w.cam_lx[k], w.cam_ly[k], w.cam_s[k], w.cam_beta[k],
                             w.cam_alpha[k], w.cam_ux[k], w.cam_uy[k], w.cam_cpsi[k],
                             w.cam_split[k], w.cam_fx[k], w.cam_fy[k], w.red[j], w.blue[j], R,
                             w.fov_half, w.occ_lo, w.occ_hi, nocc, o + IR_UNITS)
        for k in range(IR_UNITS, IR_UNITS + 4):
            o[k] = o[k] * w.cam_scale
        # ground: unit 0 sees dark areas (none in these arenas), unit 1 the grey nest
        w.in_nest[i] = in_nest(w, w.x[i], w.y[i])
        o[13] = 1.0 if w.in_nest[i] else 0.0
        if w.task == TASK_FORAGING:
            o[14] = w.battery[i] / <double>BATTERY_FULL
            o[15] = 1.0


cdef inline void leds_from_actions(World* w) noexcept nogil:
    """LED states from the action buffer: on when the action is > 0 (corrected), or when
    1 + (a - 1) / 2 > 0.5 (the reference's test, on its single-precision buffer)."""
    cdef int i
    cdef double a2, a3
    for i in range(w.n):
        a2 = w.act[4 * i + 2]
        a3 = w.act[4 * i + 3]
        if w.reference:
            w.red[i] = 1.0 + ((a2 - 1.0) / 2.0) > 0.5
            w.blue[i] = 1.0 + ((a3 - 1.0) / 2.0) > 0.5
        else:
            w.red[i] = clip_action(a2) > 0.0
            w.blue[i] = clip_action(a3) > 0.0


cdef inline void episode_start(World* w) noexcept nogil:
    """What every episode starts with once the nest and robots are placed: LEDs from the
    action buffer, full batteries, nothing carried, an item in every cell, step 0; then
    the first observation."""
    cdef int i
    w.step = 0
    leds_from_actions(w)
    for i in range(w.n):
        w.battery[i] = BATTERY_FULL
        w.energy[i] = 1.0
        w.carried[i] = 0
        w.delivered[i] = 0
    for i in range(FOOD_GRID * FOOD_GRID):
        w.food[i] = 1
    refresh_trig(w)
    refcam_invalidate(&w.rc)
    sense_all(w)


cdef inline int world_reset(World* w, uint64_t seed) noexcept nogil:
    """New episode from ``seed``: nest, robots, the action buffer zeroed (LEDs off), full
    batteries, food; then sense."""
    if w.reference:
        taus_seed(w.rng, seed)
    else:
        rng_seed(w.rng, seed)
    cdef int i, rc
    if w.task == TASK_AGGREGATION:
        rc = ref_place_aggregation(w) if w.reference else place_aggregation(w)
    else:
        rc = ref_place_foraging(w) if w.reference else place_foraging(w)
    for i in range(4 * w.n):
        w.act[i] = 0.0
    episode_start(w)
    return rc


cdef inline double aggregation_fitness(const World* w) noexcept nogil:
    """Eq. 6-7 averaged over robots: nest_bonus * in_nest + kdist * (1 - mean distance / D)."""
    cdef int n = w.n, i, j
    cdef double diag = sqrt(2.0) * w.arena, total = 0.0, sumd, dx, dy
    for i in range(n):
        sumd = 0.0
        for j in range(n):
            if j != i:
                dx = w.x[j] - w.x[i]
                dy = w.y[j] - w.y[i]
                sumd += sqrt(dx * dx + dy * dy)
        total += w.nest_bonus * (1.0 if in_nest(w, w.x[i], w.y[i]) else 0.0)
        if n > 1:
            total += w.kdist * (1.0 - sumd / ((n - 1) * diag))
    return total / n


cdef inline double ref_aggregation_fitness(const World* w) noexcept nogil:
    """The reference's Eq. 6-7: per robot nestbonus * in_nest + kdist * (1 - c_r), c_r the sum
    over all robots (itself included) of distance / M in index order, divided by N - 1,
    M = sqrt(2 W W); the mean over robots, summed in robot order."""
    cdef int n = w.n, r, q
    cdef double M = sqrt(2.0 * w.arena * w.arena), total = 0.0, cs, dx, dy
    for r in range(n):
        cs = 0.0
        for q in range(n):
            dx = w.x[r] - w.x[q]
            dy = w.y[r] - w.y[q]
            cs += sqrt(dx * dx + dy * dy) / M
        total += w.nest_bonus * (1.0 if w.in_nest[r] else 0.0) + w.kdist * (1.0 - cs / (n - 1))
    return total / n


cdef inline int ref_forage(World* w, int i, int* dead) noexcept nogil:
    """The reference's foraging rules after robot i moved: in the nest (centre closer than
    its radius) deliver and recharge to 1; drain 0.01 (never clipped; the 100th drain after
    a recharge leaves -7.5e-16); below 0 the robot counts as dead in this step; above 0 it
    takes the item of its cell (nest cells included).  Returns the items delivered."""
    cdef int delivered = 0, cx, cy
    cdef double cell = w.arena / FOOD_GRID
    if centre_distance(w.x[i], w.y[i], w.nest_x, w.nest_y) < w.nest_r:
        delivered = w.carried[i]
        w.delivered[i] += delivered
        w.carried[i] = 0
        w.energy[i] = 1.0
    w.energy[i] -= REF_DRAIN
    if w.energy[i] < 0.0:
        dead[0] += 1
    if w.energy[i] > 0.0:
        cx = <int>(<double>(<int>w.x[i]) / cell)
        cy = <int>(<double>(<int>w.y[i]) / cell)
        cx = min(max(cx, 0), FOOD_GRID - 1)
        cy = min(max(cy, 0), FOOD_GRID - 1)
        if w.food[cy * FOOD_GRID + cx]:
            w.food[cy * FOOD_GRID + cx] = 0
            w.carried[i] += 1
    return delivered


cdef inline bint ref_world_step(World* w, const double* actions, double* reward) noexcept nogil:
    """The reference's step: the actions rounded to single precision (its buffer), the LEDs
    set; foraging counts the step first; robots moved one by one (each tested against the
    stored positions of the others) with the task's rules after each move; then all sensed.
    Aggregation scores at the last step only."""
    cdef int i, dead = 0
    cdef double r = 0.0
    for i in range(4 * w.n):
        w.act[i] = <double>(<float>actions[i])
    leds_from_actions(w)
    if w.task == TASK_FORAGING:
        w.step += 1
    for i in range(w.n):
        ref_move(w, i)
        if w.task == TASK_FORAGING:
            r += ref_forage(w, i, &dead)
    sense_all(w)
    if w.task == TASK_AGGREGATION:
        w.step += 1
        if w.step >= w.maxsteps:
            reward[0] = ref_aggregation_fitness(w)
            return True
        reward[0] = 0.0
        return False
    reward[0] = r
    return w.step >= w.maxsteps or dead == w.n


cdef inline int forage_bookkeeping(World* w, int i) noexcept nogil:
    """After robot i moved: deliver and recharge in the nest, drain, collect outside.

    Returns the number of items delivered.
    """
    cdef int delivered = 0, cx, cy
    cdef double cell = w.arena / FOOD_GRID
    cdef bint inside = in_nest(w, w.x[i], w.y[i])
    if inside:
        delivered = w.carried[i]
        w.delivered[i] += delivered
        w.carried[i] = 0
        w.battery[i] = BATTERY_FULL
    if w.battery[i] > 0:
        w.battery[i] -= 1
    if w.battery[i] > 0 and not inside:
        cx = <int>(w.x[i] / cell)
        cy = <int>(w.y[i] / cell)
        if cx >= FOOD_GRID:
            cx = FOOD_GRID - 1
        if cy >= FOOD_GRID:
            cy = FOOD_GRID - 1
        if cx < 0:                      # only after set_poses outside the arena
            cx = 0
        if cy < 0:
            cy = 0
        if w.food[cy * FOOD_GRID + cx]:
            w.food[cy * FOOD_GRID + cx] = 0
            w.carried[i] += 1
    return delivered


cdef inline bint world_step(World* w, const double* actions, double* reward) noexcept nogil:
    """Advance one step with ``actions`` (n x 4); set ``reward``; return done."""
    if w.reference:
        return ref_world_step(w, actions, reward)
    cdef int i, alive = 0
    cdef double ox, oy, oth, oc, os, r = 0.0
    cdef const double* a
    for i in range(4 * w.n):
        w.act[i] = actions[i]
    plan_moves(w, actions)
    for i in range(w.n):
        a = actions + 4 * i
        ox = w.x[i]
        oy = w.y[i]
        oth = w.th[i]
        oc = w.cth[i]
        os = w.sth[i]
        apply_move(w, i)
        if collides(w, i):
            w.x[i] = ox
            w.y[i] = oy
            w.th[i] = oth
            w.cth[i] = oc
            w.sth[i] = os
        w.red[i] = clip_action(a[2]) > 0.0
        w.blue[i] = clip_action(a[3]) > 0.0
        if w.task == TASK_FORAGING:
            r += forage_bookkeeping(w, i)
            if w.battery[i] > 0:
                alive += 1
    w.step += 1
    sense_all(w)
    if w.task == TASK_AGGREGATION:
        if w.step >= w.maxsteps:
            reward[0] = aggregation_fitness(w)
            return True
        reward[0] = 0.0
        return False
    reward[0] = r
    return w.step >= w.maxsteps or alive == 0
