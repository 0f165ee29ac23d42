# cython: language_level=3
"""The controller networks in C: feed-forward (architecture 0) and fully recurrent (2).

Same mathematics and flat parameter layout as :mod:`evorobotpy3.net` (evonet's layout):
``[biases of hidden then output neurons, if bias] [blocks, each row-major W[post, pre]]``,
repeated per robot when heterogeneous.  The weights are stored transposed (``wt[pre][post]``)
so that the inner loop runs over post-synaptic neurons with independent accumulators: the
compiler vectorises it without reordering any sum.  Each net input is
``(sum_i w_i a_i) + bias`` in increasing ``i`` order.  Activations: 1 logistic as
``0.5 + 0.5 tanh(x/2)``, 2 tanh as ``(1 - e^(-2|x|))/(1 + e^(-2|x|))`` with the sign of x
(within 2.3e-16 of ``np.tanh``; libm's ``tanh`` is about 3x slower; computed for all robots
at once, on 4 or 8 lanes with a libm-identical exp where the CPU allows: ``fastmath.tanh_rows``),
3 linear, 4 binary (``x >= 0.5``).  The sums differ from numpy's BLAS sums by rounding only.
Header-only.
"""

from libc.math cimport exp, fabs

from xdisc.fastmath cimport dense_block, dense_block2, tanh_rows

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
    double* netin                  # scratch, nneurons
    int vexp                       # tanh lanes: 0, 4 or 8 (fastmath: xd_vexp_usable)
    int wide                       # two robots' dense blocks at once on AVX-512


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


cdef inline void net_activate_block(const double* z, double* out, int count, int code,
                                    int vexp) noexcept nogil:
    """out[j] = activation(z[j]) for j < count; tanh in blocks (on lanes when ``vexp``)."""
    cdef int j
    if code == 2:
        tanh_rows(z, 0, out, 0, count, 1, vexp)
    else:
        for j in range(count):
            out[j] = net_activate(z[j], code)


cdef inline void net_step(Net* n, const double* obs, int obs_stride,
                          double* actions) noexcept nogil:
    """One synchronous update of every robot: obs (nrobots x obs_stride) -> actions (x no)."""
    cdef int r, i, j, l, nrec, npre, first
    cdef double* act
    cdef const double* wt
    cdef const double* b
    cdef double* z = n.netin
    cdef double* zr
    if n.arch == NET_FULLY_RECURRENT:
        # every robot's net inputs first (z row r at z + r * stride_rec), then the
        # activations of all robots in one pass: the same operations, grouped
        nrec = n.nneurons - n.ni
        for r in range(n.nrobots):
            act = n.act + r * n.nneurons
            for i in range(n.ni):
                act[i] = obs[r * obs_stride + i]
        r = 0
        while r + 1 < n.nrobots:            # two robots at a time, biases included
            dense_block2(n.wt + (r if n.nsets > 1 else 0) * n.set_weights,
                         n.wt + (r + 1 if n.nsets > 1 else 0) * n.set_weights,
                         n.act + r * n.nneurons, n.act + (r + 1) * n.nneurons, n.nneurons,
                         n.stride_rec, z + r * n.stride_rec, z + (r + 1) * n.stride_rec,
                         n.bias + (r if n.nsets > 1 else 0) * n.set_bias,
                         n.bias + (r + 1 if n.nsets > 1 else 0) * n.set_bias, nrec, n.wide)
            r += 2
        if r < n.nrobots:
            zr = z + r * n.stride_rec
            b = n.bias + (r if n.nsets > 1 else 0) * n.set_bias
            dense_block(n.wt + (r if n.nsets > 1 else 0) * n.set_weights,
                        n.act + r * n.nneurons, n.nneurons, n.stride_rec, zr)
            for j in range(nrec):
                zr[j] = zr[j] + b[j]
        if n.afun == n.ofun and n.afun == 2:
            tanh_rows(z, n.stride_rec, n.act + n.ni, n.nneurons, nrec, n.nrobots, n.vexp)
        else:
            for r in range(n.nrobots):
                act = n.act + r * n.nneurons
                zr = z + r * n.stride_rec
                net_activate_block(zr, act + n.ni, n.nh, n.afun, n.vexp)
                net_activate_block(zr + n.nh, act + n.ni + n.nh, nrec - n.nh, n.ofun, n.vexp)
        for r in range(n.nrobots):
            act = n.act + r * n.nneurons
            for j in range(n.no):
                actions[r * n.no + j] = act[n.nneurons - n.no + j]
        return
    for r in range(n.nrobots):
        act = n.act + r * n.nneurons
        wt = n.wt + (r if n.nsets > 1 else 0) * n.set_weights
        b = n.bias + (r if n.nsets > 1 else 0) * n.set_bias
        for i in range(n.ni):
            act[i] = obs[r * obs_stride + i]
        # feed-forward: layer by layer
        first = 0          # index of the first neuron of the source layer
        npre = n.ni
        for l in range(n.nlayers):
            dense_block(wt, act + first, npre, n.stride_h, z)
            wt = wt + npre * n.stride_h
            for j in range(n.nh):
                z[j] = z[j] + b[l * n.nh + j]
            net_activate_block(z, act + n.ni + l * n.nh, n.nh, n.afun, n.vexp)
            first = n.ni + l * n.nh
            npre = n.nh
        dense_block(wt, act + first, npre, n.stride_o, z)
        for j in range(n.no):
            z[j] = z[j] + b[n.nlayers * n.nh + j]
        net_activate_block(z, act + n.nneurons - n.no, n.no, n.ofun, n.vexp)
        for j in range(n.no):
            actions[r * n.no + j] = act[n.nneurons - n.no + j]


cdef inline void net_reset(Net* n) noexcept nogil:
    cdef int k
    for k in range(n.nrobots * n.nneurons):
        n.act[k] = 0.0
