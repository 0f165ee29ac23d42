"""Tests of evorobotpy3.policy.net and evorobotpy3.policy.normalizer.

The forward pass is checked against an independent, loop-based re-implementation of
evonet's update rule (blocks written out by hand below, parameters read sequentially as
the C code does) and against a network small enough to compute by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from evorobotpy3.policy.net import NOISE_CHUNK, Network
from evorobotpy3.policy.normalizer import Normalizer, ObservationStats

# ---------------------------------------------------------------- parameter counts

COUNTS = [
    ("FF 26-50-6 bias", 26, 6, dict(nhiddens=50, bias=1), 1656),
    ("FF 15-50-3 bias", 15, 3, dict(nhiddens=50, bias=1), 953),
    ("fully recurrent 14-10-4", 14, 4, dict(nhiddens=10, bias=1, architecture=2), 406),
    ("fully recurrent 16-10-4", 16, 4, dict(nhiddens=10, bias=1, architecture=2), 434),
    ("recurrent 14-10-4", 14, 4, dict(nhiddens=10, bias=1, architecture=1), 310),
    ("LSTM 14-10-4", 14, 4, dict(nhiddens=10, bias=1, architecture=3), 1014),
    ("FF 26-50-50-6", 26, 6, dict(nhiddens=50, nlayers=2, bias=1), 4206),
    ("FF 26-50-6 no bias", 26, 6, dict(nhiddens=50, bias=0), 1600),
    ("perceptron 26-6", 26, 6, dict(nhiddens=0, bias=1), 162),
    ("FF 26-50-6 action_noise 2", 26, 6, dict(nhiddens=50, bias=1, action_noise=2), 1662),
]


@pytest.mark.parametrize("label,ni,no,kw,expected", COUNTS, ids=[c[0] for c in COUNTS])
def test_parameter_counts(label, ni, no, kw, expected):
    net = Network(ni, no, **kw)
    assert net.nparams == expected
    assert net.init_params(1).size == expected


def test_heterogeneous_count_and_bins_count():
    het = Network(14, 4, nhiddens=10, bias=1, architecture=2, nrobots=5, heterogeneous=1)
    assert het.nparams == 5 * 406
    # homogeneous swarms share one block
    assert Network(14, 4, nhiddens=10, bias=1, architecture=2, nrobots=5).nparams == 406
    # bins: noutputs * nbins output units
    assert Network(3, 2, nhiddens=4, bias=1, nbins=5).nparams == (4 + 10) + 3 * 4 + 4 * 10


def test_layout_order_matches_evonet():
    net = Network(26, 6, nhiddens=50, bias=1, action_noise=2)
    assert [(name, off, shape) for name, off, shape in net.layout()] == [
        ("bias", 0, (56,)), ("in->h1", 56, (50, 26)), ("h1->out", 1356, (6, 50)),
        ("logstd", 1656, (6,))]


# ---------------------------------------------------------------- reference implementation

def _tanh(x):
    return math.tanh(x)


def _act(code, x):
    if code == 1:
        return 1.0 / (1.0 + math.exp(-x))
    if code == 2:
        return _tanh(x)
    if code == 3:
        return x
    return 1.0 if x >= 0.5 else -1.0


def _blocks(arch, ni, nh, no, nlayers):
    """evonet's block list: ('c', post, npost, pre, npre), ('u', first, n), ('l', ...)."""
    if arch == 0:
        if nh == 0:
            return [("c", ni, no, 0, ni), ("u", ni, no)]
        per = nh // nlayers
        out, pre, npre = [], 0, ni
        for layer in range(nlayers):
            post = ni + layer * per
            out += [("c", post, per, pre, npre), ("u", post, per)]
            pre, npre = post, per
        return out + [("c", ni + nh, no, pre, npre), ("u", ni + nh, no)]
    if arch == 1:
        return [("c", ni, nh, 0, ni), ("c", ni, nh, ni, nh), ("u", ni, nh),
                ("c", ni + nh, no, ni, nh), ("c", ni + nh, no, ni + nh, no), ("u", ni + nh, no)]
    if arch == 2:
        return [("c", ni, nh + no, 0, ni + nh + no), ("u", ni, nh + no)]
    return [("l", ni, nh, 0, ni + nh), ("u", ni, nh), ("c", ni + nh, no, ni, nh),
            ("u", ni + nh, no)]


class ReferenceNet:
    """Evonet's updateNet for one robot, written as plain loops (our documented fixes: net
    inputs start at 0 without bias, exact tanh)."""

    def __init__(self, ni, no, nh, arch, bias, afunction, out_type, nlayers=1):
        self.ni, self.nh, self.no = ni, nh * (nlayers if arch == 0 else 1), no
        self.arch, self.bias = arch, bias
        self.blocks = _blocks(arch, ni, self.nh, no, nlayers)
        n = ni + self.nh + no
        self.types = [0] * ni + [3 if arch == 3 else afunction] * self.nh + [out_type] * no
        self.act = [0.0] * n
        self.cell = [0.0] * n

    def step(self, params, obs):
        ni, n = self.ni, len(self.act)
        k = 0
        net = [0.0] * n
        if self.bias:
            for i in range(ni, n):
                net[i] = params[k]
                k += 1
        for i in range(ni):
            self.act[i] = float(obs[i])
        for blk in self.blocks:
            if blk[0] == "c":
                _, post, npost, pre, npre = blk
                for t in range(post, post + npost):
                    for i in range(pre, pre + npre):
                        net[t] += self.act[i] * params[k]
                        k += 1
            elif blk[0] == "l":
                _, post, npost, pre, npre = blk
                for t in range(post, post + npost):
                    g = []
                    for _gate in range(4):
                        s = 0.0
                        for i in range(pre, pre + npre):
                            s += self.act[i] * params[k]
                            k += 1
                        g.append(s)
                    f = 1.0 / (1.0 + math.exp(-(g[0] + 1.0)))
                    ig = 1.0 / (1.0 + math.exp(-g[1]))
                    og = 1.0 / (1.0 + math.exp(-g[2]))
                    cand = _tanh(g[3])
                    self.cell[t] = self.cell[t] * f + cand * ig
                    net[t] = _tanh(self.cell[t]) * og
            else:
                _, first, count = blk
                for t in range(first, first + count):
                    self.act[t] = _act(self.types[t], net[t])
        return np.array(self.act[ni + self.nh:]), k


ARCH_CASES = [
    ("ff", dict(architecture=0, nhiddens=3, bias=1, afunction=2, out_type=2)),
    ("ff-2layers-logistic", dict(architecture=0, nhiddens=3, nlayers=2, bias=1, afunction=1,
                                 out_type=3)),
    ("perceptron-binary", dict(architecture=0, nhiddens=0, bias=1, out_type=4)),
    ("recurrent", dict(architecture=1, nhiddens=3, bias=1, afunction=2, out_type=1)),
    ("recurrent-nobias", dict(architecture=1, nhiddens=3, bias=0, afunction=3, out_type=2)),
    ("fully-recurrent", dict(architecture=2, nhiddens=3, bias=1, afunction=2, out_type=2)),
    ("fully-recurrent-mixed", dict(architecture=2, nhiddens=3, bias=1, afunction=1,
                                   out_type=3)),
    ("lstm", dict(architecture=3, nhiddens=3, bias=1, out_type=2)),
]


@pytest.mark.parametrize("label,kw", ARCH_CASES, ids=[c[0] for c in ARCH_CASES])
@pytest.mark.parametrize("nrobots,heterogeneous", [(1, 0), (3, 0), (3, 1)])
def test_forward_matches_reference_loops(label, kw, nrobots, heterogeneous):
    ni, no = 4, 2
    net = Network(ni, no, nrobots=nrobots, heterogeneous=heterogeneous, **kw)
    rng = np.random.default_rng(7)
    params = rng.normal(0.0, 0.8, net.nparams)
    net.set_params(params)
    net.reset(nrobots)
    refs = [ReferenceNet(ni, no, kw["nhiddens"], kw["architecture"], kw["bias"],
                         kw.get("afunction", 2), kw.get("out_type", 2), kw.get("nlayers", 1))
            for _ in range(nrobots)]
    block = net.block_size
    for _ in range(6):
        obs = rng.normal(0.0, 1.5, (nrobots, ni))
        got = net.forward(obs).copy()
        for r, ref in enumerate(refs):
            p = params[r * block:(r + 1) * block] if heterogeneous else params
            expected, used = ref.step(p, obs[r])
            assert used == block
            np.testing.assert_allclose(got[r], expected, rtol=1e-12, atol=1e-12)


def test_tiny_network_by_hand():
    # 2 inputs, 1 tanh hidden, 1 linear output, biases: layout [bh, bo, w_h0, w_h1, w_o]
    net = Network(2, 1, nhiddens=1, bias=1, afunction=2, out_type=3)
    net.set_params(np.array([0.1, -0.2, 0.5, -1.0, 2.0]))
    net.reset(1)
    out = net.forward(np.array([[1.0, 0.25]]))
    assert out[0, 0] == pytest.approx(2.0 * math.tanh(0.1 + 0.5 - 0.25) - 0.2, abs=1e-15)
    # fully recurrent 1 input, 1 hidden, 1 output (tanh): rows over [in, h, out]
    fr = Network(1, 1, nhiddens=1, bias=0, architecture=2)
    fr.set_params(np.array([1.0, 0.5, 0.0, 0.0, 2.0, -1.0]))
    fr.reset(1)
    first = fr.forward(np.array([[0.3]]))[0, 0]
    h1 = math.tanh(0.3)
    assert first == pytest.approx(math.tanh(0.0), abs=1e-15)        # inputs reach outputs
    second = fr.forward(np.array([[0.3]]))[0, 0]                   # only through h(t-1)
    assert second == pytest.approx(math.tanh(2.0 * h1 - 0.0), abs=1e-15)


def test_recurrent_state_reset_between_episodes():
    rng = np.random.default_rng(3)
    for arch in (1, 2, 3):
        net = Network(5, 2, nhiddens=4, bias=1, architecture=arch)
        net.set_params(net.init_params(11) + rng.normal(0, 0.3, net.nparams))
        obs = rng.normal(size=(8, 1, 5))
        net.reset(1)
        first = np.array([net.forward(o).copy() for o in obs])
        assert not np.allclose(first[1], first[0]) or not np.allclose(first[2], first[1])
        net.reset(1)
        again = np.array([net.forward(o).copy() for o in obs])
        np.testing.assert_array_equal(first, again)
        # without the reset the state carries over and the outputs differ
        carried = np.array([net.forward(o).copy() for o in obs])
        assert not np.array_equal(carried, first)


def test_forward_rejects_wrong_shape():
    net = Network(3, 2, nhiddens=2)
    net.reset(2)
    with pytest.raises(ValueError):
        net.forward(np.zeros((1, 3)))
    with pytest.raises(ValueError):
        net.set_params(np.zeros(net.nparams + 1))


@pytest.mark.parametrize("kw", [dict(architecture=2, nlayers=2), dict(architecture=1, nhiddens=0),
                                dict(nbins=3, action_noise=2), dict(winit=5), dict(nbins=21)])
def test_impossible_networks_raise(kw):
    with pytest.raises(ValueError):
        Network(3, 2, **kw)


# ---------------------------------------------------------------- noise, clip, bins

def test_action_noise_fixed_std_is_seeded_and_additive():
    base = Network(3, 2, nhiddens=4, bias=1)
    noisy = Network(3, 2, nhiddens=4, bias=1, action_noise=1, action_noise_range=0.05)
    p = base.init_params(2)
    base.set_params(p)
    noisy.set_params(p)
    base.reset(2)
    noisy.reset(2, np.random.default_rng(99))
    expected_rng = np.random.default_rng(99)
    obs = np.random.default_rng(1).normal(size=(NOISE_CHUNK + 5, 2, 3))
    for o in obs:   # crosses a noise-chunk boundary
        diff = noisy.forward(o) - base.forward(o)
        np.testing.assert_allclose(diff, 0.05 * expected_rng.standard_normal((2, 2)),
                                   rtol=0, atol=1e-15)
    with pytest.raises(ValueError):
        noisy.reset(2)
        noisy.forward(obs[0])


def test_action_noise_evolved_log_std():
    net = Network(3, 2, nhiddens=0, bias=0, action_noise=2, out_type=3)
    p = np.zeros(net.nparams)
    p[-2:] = [np.log(0.5), np.log(2.0)]
    net.set_params(p)
    net.reset(1, np.random.default_rng(5))
    eps = np.random.default_rng(5).standard_normal((3, 1, 2))
    for t in range(3):
        np.testing.assert_allclose(net.forward(np.zeros((1, 3)))[0], eps[t, 0] * [0.5, 2.0],
                                   atol=1e-15)


def test_clip_and_bins():
    # perceptron, linear output equal to input 0: clip bounds it to +-5
    net = Network(2, 1, nhiddens=0, out_type=3, clip=1)
    net.set_params(np.array([1.0, 0.0]))
    net.reset(1)
    assert net.forward(np.array([[12.0, 0.0]]))[0, 0] == 5.0
    assert net.forward(np.array([[-7.0, 0.0]]))[0, 0] == -5.0
    # bins: 1 actuator, 3 units, unit j copies input j: argmax j -> -1 + j
    bins = Network(3, 1, nhiddens=0, out_type=3, nbins=3)
    bins.set_params(np.eye(3).ravel())
    bins.reset(2)
    out = bins.forward(np.array([[0.9, 0.1, 0.2], [0.0, 0.1, 0.5]]))
    np.testing.assert_array_equal(out, [[-1.0], [1.0]])
    assert bins.forward(np.array([[0.0, 3.0, 0.0], [1.0, 1.0, 0.0]]))[:, 0].tolist() == [0.0, -1.0]


# ---------------------------------------------------------------- initialisation

def _block(net, params, name):
    for n, off, shape in net.layout():
        if n == name:
            return params[off:off + int(np.prod(shape))].reshape(shape)
    raise KeyError(name)


def test_xavier_statistics():
    net = Network(26, 6, nhiddens=50, bias=1, winit=0)
    p = np.concatenate([net.init_params(s) for s in range(20)])
    blocks = [net.init_params(s) for s in range(20)]
    w1 = np.concatenate([_block(net, b, "in->h1").ravel() for b in blocks])
    w2 = np.concatenate([_block(net, b, "h1->out").ravel() for b in blocks])
    assert np.std(w1) == pytest.approx(math.sqrt(2 / 76), rel=0.03)       # 0.1622
    assert np.std(w2) == pytest.approx(math.sqrt(2 / 56), rel=0.05)       # 0.1890
    assert abs(np.mean(w1)) < 0.01
    assert np.all(_block(net, blocks[0], "bias") == 0.0)
    assert p.size == 20 * 1656
    fr = Network(14, 4, nhiddens=10, bias=1, architecture=2)
    w = np.concatenate([fr.init_params(s)[14:] for s in range(30)])
    assert np.std(w) == pytest.approx(0.2182, rel=0.03)
    rec = Network(14, 4, nhiddens=10, architecture=1)
    ws = [rec.init_params(s) for s in range(30)]
    ih = np.concatenate([_block(rec, q, "in->h").ravel() for q in ws])
    assert np.std(ih) == pytest.approx(math.sqrt(2 / (14 + 10 + 10)), rel=0.04)


def test_init_is_seeded():
    net = Network(5, 2, nhiddens=4, bias=1, winit=1)
    np.testing.assert_array_equal(net.init_params(3), net.init_params(3))
    assert not np.array_equal(net.init_params(3), net.init_params(4))


def test_normc_row_norms():
    net = Network(26, 6, nhiddens=50, bias=1, winit=1, out_type=3)
    p = net.init_params(5)
    np.testing.assert_allclose(np.linalg.norm(_block(net, p, "in->h1"), axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(_block(net, p, "h1->out"), axis=1), 0.01)
    tanh_out = Network(26, 6, nhiddens=50, winit=1, out_type=2)
    q = tanh_out.init_params(5)
    np.testing.assert_allclose(np.linalg.norm(_block(tanh_out, q, "h1->out"), axis=1), 1.0)
    # recurrent: the incoming vector of a neuron spans two blocks
    rec = Network(4, 2, nhiddens=3, architecture=1, winit=1, out_type=3)
    r = rec.init_params(1)
    hid = np.hstack([_block(rec, r, "in->h"), _block(rec, r, "h->h")])
    out = np.hstack([_block(rec, r, "h->out"), _block(rec, r, "out->out")])
    np.testing.assert_allclose(np.linalg.norm(hid, axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 0.01)
    # LSTM: every gate row of every cell, not a quarter of them
    lstm = Network(4, 2, nhiddens=3, architecture=3, winit=1)
    g = _block(lstm, lstm.init_params(2), "in,h->lstm")
    np.testing.assert_allclose(np.linalg.norm(g, axis=2), 1.0)


def test_uniform_init():
    net = Network(10, 3, nhiddens=20, architecture=3, winit=2, wrange=0.3)
    p = net.init_params(4)
    assert np.all(np.abs(p) <= 0.3)
    assert np.var(p) == pytest.approx(0.09 / 3, rel=0.1)


# ---------------------------------------------------------------- normalisation

def test_normalizer_statistics_and_protocol():
    rng = np.random.default_rng(0)
    data = rng.normal([1.0, -2.0, 0.0], [2.0, 0.5, 0.01], size=(500, 3))
    norm = Normalizer(3)
    np.testing.assert_array_equal(norm.mean, 0.0)
    np.testing.assert_array_equal(norm.std, 1.0)
    stats = ObservationStats(3)
    for chunk in np.split(data, 5):
        stats.add(chunk)
    vec = stats.vector()
    assert vec.size == 7 and vec[-1] == 500
    norm.update(vec)
    count = 500.01
    mean = data.sum(0) / count
    var = np.maximum((np.square(data).sum(0) + 0.01) / count - mean**2, 0.01)
    np.testing.assert_allclose(norm.mean, mean, rtol=1e-12)
    np.testing.assert_allclose(norm.std, np.sqrt(var), rtol=1e-12)
    assert norm.std[2] == pytest.approx(0.1)                      # variance floor
    np.testing.assert_allclose(norm.mean, data.mean(0), atol=1e-3)
    # updates accumulate (never reset during a run)
    norm.update(vec)
    np.testing.assert_allclose(norm.count, 1000.01)


def test_normalizer_state_roundtrip_and_suffix():
    norm = Normalizer(2)
    norm.update(np.array([4.0, 2.0, 20.0, 8.0, 4.0]))
    other = Normalizer(2)
    other.set_state(norm.get_state())
    np.testing.assert_array_equal(other.vectors(), norm.vectors())
    loaded = Normalizer(2)
    loaded.load_vectors(norm.vectors())
    np.testing.assert_array_equal(loaded.mean, norm.mean)
    np.testing.assert_array_equal(loaded.std, norm.std)
    with pytest.raises(ValueError):
        loaded.load_vectors(np.array([0.0, 0.0, 1.0, -1.0]))
    with pytest.raises(ValueError):
        loaded.update(np.zeros(3))


def test_network_applies_normalisation_in_place_updates():
    net = Network(3, 2, nhiddens=4, bias=1, normalize=1, clip=1)
    raw = Network(3, 2, nhiddens=4, bias=1, clip=1)
    p = net.init_params(1)
    net.set_params(p)
    raw.set_params(p)
    net.normalizer.update(np.array([3.0, -3.0, 30.0, 9.0, 9.0, 9000.0, 10.0]))
    net.reset(1)
    raw.reset(1)
    obs = np.array([[0.5, 2.0, 70.0]])
    expected = raw.forward((obs - net.normalizer.mean) / net.normalizer.std)
    np.testing.assert_allclose(net.forward(obs), expected, rtol=1e-14)
