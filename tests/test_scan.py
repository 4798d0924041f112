"""The parallel prefix sum equals numpy.cumsum, for awkward sizes too."""
import numpy as np
import pytest
import taichi as ti

from taichi_sph.scan import PrefixSum


@pytest.mark.parametrize("n", [0, 1, 2, 3, 4, 7, 8, 16, 31, 64, 127, 1000, 1024, 1025, 65537])
def test_prefix_sum_equals_cumsum(n):
    rng = np.random.default_rng(n)
    values = rng.integers(0, 50, size=n).astype(np.int32)
    a = ti.field(ti.i32, n + 1)
    a.from_numpy(np.append(values, np.int32(-12345)))  # the total slot must be overwritten
    PrefixSum(n).scan(a)
    out = a.to_numpy()
    expected = np.concatenate([[0], np.cumsum(values)]).astype(np.int64)
    np.testing.assert_array_equal(out, expected)


def test_prefix_sum_of_one_huge_cell():
    # Every particle in one cell (the dense clump): the scan must carry the whole count.
    n = 1000
    values = np.zeros(n, np.int32)
    values[n // 2] = 123456
    a = ti.field(ti.i32, n + 1)
    a.from_numpy(np.append(values, np.int32(0)))
    PrefixSum(n).scan(a)
    out = a.to_numpy()
    assert out[n // 2] == 0 and out[n // 2 + 1] == 123456 and out[n] == 123456
