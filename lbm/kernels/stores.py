"""Non-temporal ("streaming") stores of whole 64-byte cache lines, for the bulk kernels.

A two-grid kernel that writes ``g`` with ordinary stores makes the memory system read every
line of ``g`` before it is overwritten (write-allocate): 360 B of traffic per fp64 D3Q15 update
instead of 240 B. A non-temporal store writes a full line without reading it
(:func:`lbm.kernels.intrinsics.stream_line`). Non-temporal stores are weakly ordered: a thread
issues a fence after its last one, before the results are read by another thread.

They only pay when the grid does not stay in the last-level cache (a non-temporal store evicts
the line): the kernels use them when ``g`` has at least :data:`STREAM_MIN_BYTES`.
"""

import numpy as np
from numba import njit, uint64

from lbm.kernels import OPT, ROW
from lbm.kernels.intrinsics import LINE_BYTES, fence

#: smallest population grid (bytes) written with streaming stores; twice the 32 MiB L3 of the
#: reference machine: below that, ``f`` and ``g`` may both stay in the cache
STREAM_MIN_BYTES = 1 << 26


@njit(**ROW)
def line_offset(a):
    """Position of ``a[0]`` inside its 64-byte line, in elements."""
    return (a.ctypes.data % LINE_BYTES) // a.itemsize


@njit(**OPT)
def empty_on_line(n, dtype):
    """An uninitialised 1-D array of ``n`` elements of ``dtype`` whose first element starts a
    64-byte line. numpy and numba start large arrays 16 or 32 bytes into a line, and the bulk
    kernels' speed then depends on where: at 16 bytes in, every other 32-byte (AVX2) vector
    access straddles two lines. Measured in one process, in-place BGK fp64 at 160^3 on AVX2:
    119-141 MLUPS over row-buffer offsets of 0-48 bytes from the population buffer's, 120-134
    with both buffers where numpy and the heap put them, 154-156 with both on lines."""
    return on_line(np.empty(n + LINE_BYTES, dtype), n)


@njit(**OPT)
def on_line(raw, n):
    """The ``n`` elements of ``raw`` (``n + LINE_BYTES`` long: a line's worth of any type to
    spare) that start on a 64-byte line, as a view of ``raw``."""
    line = LINE_BYTES // raw.itemsize
    k = (line - line_offset(raw)) % line
    return raw[k:k + n]


def full_on_line(shape, dtype, value):
    """``np.full(shape, value, dtype)`` (C order) starting on a 64-byte line, as
    :func:`empty_on_line` places it: the lattice arrays, whose x rows are then whole lines
    when ``nx`` times the item size is a multiple of 64 B. Pull scheme at 160^3, one process:
    BGK / PSM fp64 +3-4% / +2-6%, fp32 +6% / +12-15%; the solids arrays of the in-place PSM
    fp64 +2%.

    Allocated by numpy, not inside a kernel: numpy asks the kernel for transparent huge
    pages on large arrays (``madvise``), numba's allocator does not. On this machine (huge
    pages on request only) the paper's lattice held none of its 724 MB of fp32 populations
    and solid arrays in huge pages before, 718 MB after; its LBM step without the mapping
    took 80.2-84.9 ms against 82.2-85.7 (eight alternating rounds in one process; the
    lbmpy peer of the benchmark always had numpy's arrays)."""
    shape = tuple(int(n) for n in shape)
    n = int(np.prod(shape))
    out = on_line(np.empty(n + LINE_BYTES, dtype), n).reshape(shape)
    out.fill(value)
    return out


@njit(**ROW)
def flush_rows(dst, off, pend, pnext):
    """Write the pending partial lines left by :func:`lbm.kernels.rows.store_block` with
    ordinary stores, then a :func:`lbm.kernels.intrinsics.fence`: once per thread, after its
    last row.

    ``pend[q * L : (q + 1) * L]`` holds the start of the line of direction ``q`` that ends
    before ``dst[pnext[q]]`` (``pnext[q] = -1``: nothing pending); ``off`` is
    :func:`line_offset` of ``dst``, ``L`` = 64 B / item.
    """
    line = LINE_BYTES // dst.itemsize
    for q in range(pnext.shape[0]):
        if pnext[q] >= 0:
            k = (off + pnext[q]) % line
            for i in range(k):
                dst[uint64(pnext[q] - k + i)] = pend[uint64(q * line + i)]
            pnext[q] = -1
    fence()
