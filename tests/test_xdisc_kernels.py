"""xdisc's vector kernels give bit-identical results to the scalar code they replace.

The fused network computes tanh on 4 lanes (AVX2 + FMA) with an exp that repeats glibc's
``exp`` operation by operation; these tests check the lanes against the scalar path and
libm, the exp table against its definition, and whole episodes with the lanes on and off.
"""

import math
from fractions import Fraction

import numpy as np
import pytest

core = pytest.importorskip("xdisc.core")
from xdisc import Simulator, net_layout  # noqa: E402


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def _tanh_inputs():
    rng = np.random.default_rng(7)
    edges = [0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e-17, -1e-17, 2.0 ** -56, 19.5, -19.5,
             19.500000000000004, 25.0, -700.0, 1e308, np.inf, -np.inf, np.nan]
    return np.concatenate([edges, rng.standard_normal(200_000) * 8.0,
                           rng.uniform(-20.0, 20.0, 100_000)])


def test_lane_tanh_equals_scalar_tanh_bit_for_bit():
    t = _tanh_inputs()
    scalar = core.tanh_blocks(t, False)
    lanes = core.tanh_blocks(t, True)
    assert np.array_equal(_bits(scalar), _bits(lanes))
    finite = np.isfinite(t)
    assert np.abs(scalar[finite] - np.tanh(t[finite])).max() < 5e-16
    assert np.isnan(scalar[~np.isfinite(t) & np.isnan(t)]).all()


def test_exp_table_follows_its_definition():
    # tab[2k] = bits of the double nearest (2^(k/128) - H) / H, tab[2k+1] = bits of H - (k << 45),
    # H = the double nearest 2^(k/128); 2^(k/128) to 160 bits by integer square roots
    tab = core.exp_table()
    if not tab.any():
        pytest.skip("no 4-lane exp on this platform")
    for k in range(128):
        x = 1 << (k + 128 * 160)
        for _ in range(7):
            x = math.isqrt(x)
        exact = Fraction(x, 1 << 160)
        h = float(exact)
        t = float((exact - Fraction(h)) / Fraction(h))
        assert int(tab[2 * k]) == int(np.float64(t).view(np.uint64))
        assert int(tab[2 * k + 1]) == (int(np.float64(h).view(np.uint64)) - (k << 45)) % 2 ** 64


@pytest.mark.parametrize("task", ["aggregation", "foraging"])
@pytest.mark.parametrize("arch", [2, 0])
def test_episodes_identical_with_lanes_on_and_off(task, arch):
    sim = Simulator(task, nrobots=10, maxsteps=300)
    lay = net_layout(sim.ninputs, 4, arch, 10, 1, 1)
    for scale in (1.0, 0.3):
        params = np.random.default_rng(2).standard_normal(lay["nparams"]) * scale
        sim.vector_tanh = True
        fit_on, steps_on = sim.evaluate(params, [3, 4], architecture=arch)
        sim.vector_tanh = False
        assert not sim.vector_tanh
        fit_off, steps_off = sim.evaluate(params, [3, 4], architecture=arch)
        assert steps_on == steps_off
        assert np.array_equal(_bits(fit_on), _bits(fit_off))
