"""Bytes per cell update and the roofline model for D3Q15 kernels.

A fused stream-collide update of one cell with two population grids (read ``f``, write ``g``)
moves ``Q = 15`` populations in and 15 out:

=================================================  ==========  =========
traffic per cell update                             fp64        fp32
=================================================  ==========  =========
read f + write g (STREAM convention; = AA pattern)    240 B       120 B
+ write-allocate of g (what DRAM really moves)       360 B       180 B
=================================================  ==========  =========

The partially saturated cells (PSM) kernels add what they read per cell besides the populations;
the caller lists those arrays (ours: ``eps`` 2 x float32 + ``ids`` 2 x int32 = 16 B; lbmpy:
``B`` + ``u_s``, 4 values = 32 B fp64 / 16 B fp32). Particle tables (N x 3) stay in cache and
are not counted.

Convention: the bandwidth of :mod:`benchmarks.bandwidth` is a copy with *ordinary* stores counted
as bytes read + bytes written, so it pays the write-allocate without counting it, exactly like a
two-grid kernel counted at 240 B. Roofline MLUPS = bandwidth / bytes per update is therefore
consistent for two-grid kernels. An in-place (AA-pattern / esoteric-pull) kernel or one with
non-temporal stores avoids the write-allocate and can legitimately exceed this roofline by up to
360/240 = 1.5x; the 360 B figure is reported too (``bytes_per_update_with_write_allocate``). Our
kernels use non-temporal stores on grids of at least ``lbm.kernels.stores.STREAM_MIN_BYTES``.

For a like-for-like figure :func:`dram_fraction` compares what DRAM really moves: the kernel's
bytes including the write-allocate it pays (none in place or with non-temporal stores) against
the copy's bytes including its own write-allocate (1.5 x its counted bandwidth).
"""

from __future__ import annotations

Q = 15
ITEMSIZE = {"fp64": 8, "fp32": 4}


def population_bytes(precision: str, write_allocate: bool) -> int:
    """Population bytes per cell update: ``Q`` read + ``Q`` written (+ ``Q`` write-allocate)."""
    streams = 3 if write_allocate else 2
    return streams * Q * ITEMSIZE[precision]


def roofline_mlups(bandwidth_gb_s: float, bytes_per_update: float) -> float:
    """Roofline cell updates per second in millions: ``bandwidth / bytes_per_update``."""
    return bandwidth_gb_s * 1e9 / bytes_per_update / 1e6


def dram_fraction(mlups: float | None, dram_bytes_per_update: float,
                  copy_gb_s: float) -> float | None:
    """Fraction of the DRAM traffic of the ordinary-store copy (counted bandwidth x 3/2, its
    write-allocate included) that a kernel moving ``dram_bytes_per_update`` achieves."""
    if mlups is None:
        return None
    return mlups * 1e6 * dram_bytes_per_update / (1.5 * copy_gb_s * 1e9)
