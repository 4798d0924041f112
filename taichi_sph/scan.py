"""Exclusive prefix sum over an i32 field, in three parallel passes, on every Taichi backend.

Taichi 1.7.4's PrefixSumExecutor raises on ti.cpu and was seen to return a non-monotone scan on
Vulkan (lavapipe), so the grid uses this one. The array is cut into ~√n blocks of ~√n entries:
(1) each block sums its entries, (2) one thread scans the block sums, (3) each block rewrites its
entries as running sums from its offset. Every pass has O(√n) depth and there are no atomics, so
the result is the same on every backend and every run.
"""
import math

import taichi as ti


@ti.data_oriented
class PrefixSum:
    """Scans `a[0:n]` in place into exclusive sums and writes the total to `a[n]`.

    `a` must have at least n + 1 entries. Call `run` from inside a kernel: its loops stay top-level,
    so the scan costs no extra kernel launch.
    """

    def __init__(self, n: int):
        self.n = n
        self.block = max(1, math.isqrt(max(n, 1) - 1) + 1)  # ceil(sqrt(n))
        self.num_blocks = max(1, -(-n // self.block))
        self.block_sum = ti.field(ti.i32, self.num_blocks)

    @ti.func
    def run(self, a: ti.template()):
        n, block = self.n, self.block
        for b in range(self.num_blocks):
            s = 0
            for k in range(b * block, ti.min((b + 1) * block, n)):
                s += a[k]
            self.block_sum[b] = s
        ti.loop_config(serialize=True)
        for _ in range(1):
            acc = 0
            for b in range(self.num_blocks):
                s = self.block_sum[b]
                self.block_sum[b] = acc
                acc += s
            a[n] = acc
        for b in range(self.num_blocks):
            acc = self.block_sum[b]
            for k in range(b * block, ti.min((b + 1) * block, n)):
                s = a[k]
                a[k] = acc
                acc += s

    @ti.kernel
    def scan(self, a: ti.template()):
        """The scan as a kernel of its own (for tests and callers outside a kernel)."""
        self.run(a)
