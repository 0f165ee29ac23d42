# cython: language_level=3
"""The controller networks in C: feed-forward (architecture 0) and fully recurrent (2).

Same mathematics and flat parameter layout as :mod:`evorobotpy3.net` (evonet's layout):
``[biases of hidden then output neurons, if bias] [blocks, each row-major W[post, pre]]``,
repeated per robot when heterogeneous.  The weights are stored transposed (``wt[pre][post]``,
rows padded to 16 columns up to 16 receivers), so that the columns are independent sums.
Each step runs layer by layer for all robots at once (``fastmath.dense_rows``): each net input
is a chain of fused multiply-adds over the sources in increasing order, starting from 0, then
``+ bias``; the same bits on lanes (4 robots per pass on AVX-512F, 2 on AVX2 + FMA) and with
scalar C99 ``fma``.  Activations: 1 logistic as ``0.5 + 0.5 tanh(x/2)``, 2 tanh as
``(1 - e^(-2|x|))/(1 + e^(-2|x|))`` with the sign of x
(within 2.3e-16 of ``np.tanh``; libm's ``tanh`` is about 3x slower; computed for all robots
at once, on 4 or 8 lanes with a libm-identical exp where the CPU allows: ``fastmath.tanh_rows``),
3 linear, 4 binary (``x >= 0.5``).  The sums differ from numpy's BLAS sums by rounding only.
Header-only.
"""

from libc.math cimport exp, fabs

from xdisc.fastmath cimport dense_rows, tanh_rows

cdef enum:
    NET_FEEDFORWARD = 0
    NET_FULLY_RECURRENT = 2


cdef struct Net:
    int arch
    int ni, nh, nlayers, no        # nh = units per hidden layer (0 = perceptron)
    int afun, ofun
    int nrobots
    int nneurons                   # ni + nh * nlayers + no
    int nsets                      # parameter sets: nrobots if heterogeneous else 1
    int set_bias, set_weights      # per-set sizes of the transposed tables
    int stride_rec, stride_h, stride_o   # padded row lengths (16 when <= 16) of the blocks
    double* bias                   # (nsets, nneurons - ni), zeros without biases
    double* wt                     # (nsets, set_weights) transposed blocks
    double* act                    # (nrobots, nneurons)
    double* netin                  # scratch: the net inputs, nrobots rows
    int vexp                       # tanh lanes: 0, 4 or 8 (fastmath: xd_vexp_usable)
    int dense                      # dense-sum lanes: 0, 4 or 8 (fastmath: xd_dense_lanes)


cdef inline double fast_tanh(double x) noexcept nogil:
    """tanh through one exp: within 2.3e-16 of ``np.tanh`` (tested), ~3x faster than libm."""
    cdef double ax = fabs(x)
    if ax > 19.5:                  # e^(-2|x|) < 2^-56: the formula below gives exactly 1
        return 1.0 if x > 0.0 else -1.0
    cdef double t = exp(-2.0 * ax)
    cdef double y = (1.0 - t) / (1.0 + t)
    return y if x >= 0.0 else -y


cdef inline double net_activate(double x, int code) noexcept nogil:
    if code == 2:
        return fast_tanh(x)
    if code == 3:
        return x
    if code == 1:
        return 0.5 + 0.5 * fast_tanh(0.5 * x)
    return 1.0 if x >= 0.5 else -1.0


cdef inline void net_activate_rows(const double* z, int zs, double* out, int os, int count,
                                   int nrows, int code, int vexp) noexcept nogil:
    """Row r: out[r*os + j] = activation(z[r*zs + j]) for j < count; tanh of all rows at
    once (on lanes when ``vexp``)."""
    cdef int r, j
    if code == 2:
        tanh_rows(z, zs, out, os, count, nrows, vexp)
    else:
        for r in range(nrows):
            for j in range(count):
                out[r * os + j] = net_activate(z[r * zs + j], code)


cdef inline void net_step(Net* n, const double* obs, int obs_stride,
                          double* actions) noexcept nogil:
    """One synchronous update of every robot: obs (nrobots x obs_stride) -> actions (x no).

    Layer by layer for all robots at once: the net inputs of every robot (z row r at
    z + r * stride), then their activations; each robot's values are those of a robot alone.
    """
    cdef int r, i, j, l, nrec, npre, first
    cdef double* act
    cdef const double* wt = n.wt
    cdef double* z = n.netin
    cdef long ws = n.set_weights if n.nsets > 1 else 0     # per-robot table offsets
    cdef int bs = n.set_bias if n.nsets > 1 else 0
    for r in range(n.nrobots):
        act = n.act + r * n.nneurons
        for i in range(n.ni):
            act[i] = obs[r * obs_stride + i]
    if n.arch == NET_FULLY_RECURRENT:
        nrec = n.nneurons - n.ni
        dense_rows(wt, ws, n.act, n.nneurons, n.nneurons, n.stride_rec, z, n.stride_rec,
                   n.bias, bs, nrec, n.nrobots, n.dense)
        if n.afun == n.ofun:
            net_activate_rows(z, n.stride_rec, n.act + n.ni, n.nneurons, nrec, n.nrobots,
                              n.afun, n.vexp)
        else:
            net_activate_rows(z, n.stride_rec, n.act + n.ni, n.nneurons, n.nh, n.nrobots,
                              n.afun, n.vexp)
            net_activate_rows(z + n.nh, n.stride_rec, n.act + n.ni + n.nh, n.nneurons,
                              nrec - n.nh, n.nrobots, n.ofun, n.vexp)
    else:
        first = 0          # index of the first neuron of the source layer
        npre = n.ni
        for l in range(n.nlayers):
            dense_rows(wt, ws, n.act + first, n.nneurons, npre, n.stride_h, z, n.stride_h,
                       n.bias + l * n.nh, bs, n.nh, n.nrobots, n.dense)
            net_activate_rows(z, n.stride_h, n.act + n.ni + l * n.nh, n.nneurons, n.nh,
                              n.nrobots, n.afun, n.vexp)
            wt = wt + npre * n.stride_h
            first = n.ni + l * n.nh
            npre = n.nh
        dense_rows(wt, ws, n.act + first, n.nneurons, npre, n.stride_o, z, n.stride_o,
                   n.bias + n.nlayers * n.nh, bs, n.no, n.nrobots, n.dense)
        net_activate_rows(z, n.stride_o, n.act + n.nneurons - n.no, n.nneurons, n.no,
                          n.nrobots, n.ofun, n.vexp)
    for r in range(n.nrobots):
        act = n.act + r * n.nneurons
        for j in range(n.no):
            actions[r * n.no + j] = act[n.nneurons - n.no + j]


cdef inline void net_reset(Net* n) noexcept nogil:
    cdef int k
    for k in range(n.nrobots * n.nneurons):
        n.act[k] = 0.0
