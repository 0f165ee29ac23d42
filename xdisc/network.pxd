# cython: language_level=3
"""The controller networks in C: feed-forward (architecture 0) and fully recurrent (2).

Same mathematics and flat parameter layout as :mod:`evorobotpy3.net` (evonet's layout):
``[biases of hidden then output neurons, if bias] [blocks, each row-major W[post, pre]]``,
repeated per robot when heterogeneous.  The weights are stored transposed (``wt[pre][post]``)
so that the inner loop runs over post-synaptic neurons with independent accumulators: the
compiler vectorises it without reordering any sum.  Each net input is
``(sum_i w_i a_i) + bias`` in increasing ``i`` order.  Activations: 1 logistic as
``0.5 + 0.5 tanh(x/2)``, 2 tanh as ``(1 - e^(-2|x|))/(1 + e^(-2|x|))`` with the sign of x
(within 2.3e-16 of ``np.tanh``; libm's ``tanh`` is about 3x slower), 3 linear, 4 binary
(``x >= 0.5``).  The sums differ from numpy's BLAS sums by rounding only.
Header-only.
"""

from libc.math cimport exp, fabs

from xdisc.fastmath cimport dense_block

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


cdef inline void net_step(Net* n, const double* obs, int obs_stride,
                          double* actions) noexcept nogil:
    """One synchronous update of every robot: obs (nrobots x obs_stride) -> actions (x no)."""
    cdef int r, i, j, l, nrec, npre, first
    cdef double* act
    cdef const double* wt
    cdef const double* b
    cdef double* z = n.netin
    for r in range(n.nrobots):
        act = n.act + r * n.nneurons
        wt = n.wt + (r if n.nsets > 1 else 0) * n.set_weights
        b = n.bias + (r if n.nsets > 1 else 0) * n.set_bias
        for i in range(n.ni):
            act[i] = obs[r * obs_stride + i]
        if n.arch == NET_FULLY_RECURRENT:
            nrec = n.nneurons - n.ni
            dense_block(wt, act, n.nneurons, n.stride_rec, z)
            for j in range(nrec):
                z[j] = z[j] + b[j]
            for j in range(n.nh):
                act[n.ni + j] = net_activate(z[j], n.afun)
            for j in range(n.nh, nrec):
                act[n.ni + j] = net_activate(z[j], n.ofun)
        else:
            first = 0          # index of the first neuron of the source layer
            npre = n.ni
            for l in range(n.nlayers):
                dense_block(wt, act + first, npre, n.stride_h, z)
                wt = wt + npre * n.stride_h
                for j in range(n.nh):
                    act[n.ni + l * n.nh + j] = net_activate(z[j] + b[l * n.nh + j], n.afun)
                first = n.ni + l * n.nh
                npre = n.nh
            dense_block(wt, act + first, npre, n.stride_o, z)
            for j in range(n.no):
                act[n.nneurons - n.no + j] = net_activate(z[j] + b[n.nlayers * n.nh + j],
                                                          n.ofun)
        for j in range(n.no):
            actions[r * n.no + j] = act[n.nneurons - n.no + j]


cdef inline void net_reset(Net* n) noexcept nogil:
    cdef int k
    for k in range(n.nrobots * n.nneurons):
        n.act[k] = 0.0
