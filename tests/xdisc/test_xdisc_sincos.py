"""The headings' sin/cos kernel of xdisc (sincos.pxd): lanes = scalar bit for bit, accuracy."""

import math

import numpy as np
import pytest
import xdisc.core as core


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def _args():
    rng = np.random.default_rng(11)
    quarter = np.arange(-64, 65) * (np.pi / 4)
    return np.concatenate([
        rng.uniform(-1.0, 7.5, 50_000),                 # headings before wrapping
        rng.uniform(-1e5, 1e5, 20_000),
        quarter, np.nextafter(quarter, np.inf), np.nextafter(quarter, -np.inf),
        [0.0, -0.0, 1e-300, -1e-300, 2.0**20 - 1.0, -(2.0**20 - 1.0)],
    ])


@pytest.mark.parametrize("count", [1, 2, 3, 4, 5, 7, 10, 13])
def test_lanes_equal_scalar_for_every_count(count):
    x = _args()[: count * 997]
    for k in range(0, x.size - count, count * 31):
        chunk = x[k:k + count]
        lanes = core.sin_cos(chunk, True)
        scalar = core.sin_cos(chunk, False)
        assert np.array_equal(_bits(lanes[0]), _bits(scalar[0]))
        assert np.array_equal(_bits(lanes[1]), _bits(scalar[1]))


def test_lanes_equal_scalar_on_every_argument():
    x = _args()
    for lanes_out, scalar_out in zip(core.sin_cos(x, True), core.sin_cos(x, False), strict=True):
        assert np.array_equal(_bits(lanes_out), _bits(scalar_out))


def _ulps(got, want):
    return np.abs(got - want) / np.spacing(np.maximum(np.abs(want), 2.0**-1022))


def test_within_two_ulp_of_libm():
    x = _args()
    s, c = core.sin_cos(x, False)
    want_s = np.array([math.sin(v) for v in x])
    want_c = np.array([math.cos(v) for v in x])
    # near a zero of sin or cos the value is tiny and its ulp too: measure those in units of
    # the ulp of the reduced argument's scale instead (absolute error below 2^-53)
    assert np.all((_ulps(s, want_s) <= 2.0) | (np.abs(s - want_s) < 2.0**-53))
    assert np.all((_ulps(c, want_c) <= 2.0) | (np.abs(c - want_c) < 2.0**-53))
    heading = (x >= -1.0) & (x <= 7.5)
    assert np.mean(s[heading] == want_s[heading]) > 0.6      # most values are libm's own
    assert np.max(np.abs(s * s + c * c - 1.0)) < 1e-15


def test_exact_values_and_special_arguments():
    s, c = core.sin_cos([0.0, np.pi / 2, np.pi, 2.0**20, -3e7, np.inf, -np.inf, np.nan], False)
    assert s[0] == 0.0 and c[0] == 1.0
    assert s[1] == 1.0 and abs(c[1]) < 1e-16
    assert c[2] == -1.0 and abs(s[2]) < 2e-16
    # beyond 2^20 (never a heading) libm's values
    assert s[3] == math.sin(2.0**20) and c[3] == math.cos(2.0**20)
    assert s[4] == math.sin(-3e7) and c[4] == math.cos(-3e7)
    assert np.all(np.isnan(s[5:])) and np.all(np.isnan(c[5:]))
