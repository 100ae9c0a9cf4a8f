"""Bytes per cell update and the roofline model for D3Q15 kernels.

A fused stream-collide update of one cell with two population grids (read ``f``, write ``g``)
moves ``Q = 15`` populations in and 15 out:

=================================================  ==========  =========
traffic per cell update                             fp64        fp32
=================================================  ==========  =========
read f + write g (the minimum, = in-place AA)        240 B       120 B
+ write-allocate of g (ordinary stores, two grids)   360 B       180 B
=================================================  ==========  =========

The partially saturated cells (PSM) method adds what its kernel reads per cell (solid weight,
solid velocity, particle id, ...); :func:`psm_extra_bytes` counts it from the per-cell arrays the
kernel actually receives, and the caller states which arrays those are.

Roofline MLUPS = bandwidth / bytes per update. The bandwidth is the STREAM-convention copy figure
of :mod:`benchmarks.bandwidth` (bytes read + bytes written). A numba copy loop becomes ``memcpy``,
which uses non-temporal stores for large arrays and thus moves what it counts; a kernel with
ordinary stores additionally pays the write-allocate, so its "real" byte count is the 360 B row.
"""

from __future__ import annotations

Q = 15
ITEMSIZE = {"fp64": 8, "fp32": 4}


def population_bytes(precision: str, write_allocate: bool) -> int:
    """Bytes of population traffic per cell update: ``Q`` read + ``Q`` written (+ ``Q`` allocate)."""
    streams = 3 if write_allocate else 2
    return streams * Q * ITEMSIZE[precision]


def psm_extra_bytes(per_cell_arrays: dict[str, int]) -> int:
    """Bytes per cell the PSM kernel reads on top of the populations.

    ``per_cell_arrays`` maps a name (for the report) to bytes per cell of that read-only array,
    e.g. ``{"B": 8, "u_solid": 24}`` for the lbmpy kernel in fp64.
    """
    return int(sum(per_cell_arrays.values()))


def roofline_mlups(bandwidth_gb_s: float, bytes_per_update: float) -> float:
    """Roofline cell updates per second in millions: ``bandwidth / bytes_per_update``."""
    return bandwidth_gb_s * 1e9 / bytes_per_update / 1e6
