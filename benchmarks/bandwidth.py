"""Memory bandwidth of this machine, measured with a numba ``prange`` copy (STREAM "copy").

Convention (STREAM's): bandwidth = (bytes read + bytes written) / seconds = ``2 * nbytes / t``
for copying ``nbytes`` from one array into another. The write-allocate read that an ordinary
store triggers on the destination is performed by the hardware but not counted.

Kernels timed (float64, arrays far larger than the last-level cache):

* ``copy``   ``dst[i] = src[i] * one`` with ``one = 1.0`` passed at run time. Written this way so
  LLVM cannot turn the loop into a ``memcpy`` call: glibc's ``memcpy`` uses non-temporal stores
  for large copies, which skip the write-allocate and so measure a different machine than a
  stencil kernel with ordinary stores. This is the figure used for the roofline
  (``bandwidth_gb_s``), together with byte counts in the same convention (:mod:`.roofline`).
* ``memcpy`` ``dst[i] = src[i]`` (numba lowers it to ``memcpy``; reported for reference only).
"""

from __future__ import annotations

import time

import numba
import numpy as np


@numba.njit(parallel=True, cache=True)
def _copy_ordinary_stores(dst: np.ndarray, src: np.ndarray, one: float) -> None:
    """dst[i] = src[i] * one for all i (1-D float64 arrays of equal length; one = 1.0)."""
    for i in numba.prange(src.shape[0]):
        dst[i] = src[i] * one


@numba.njit(parallel=True, cache=True)
def _copy_memcpy(dst: np.ndarray, src: np.ndarray) -> None:
    """dst[i] = src[i]; LLVM turns each thread's chunk into a ``memcpy`` call."""
    for i in numba.prange(src.shape[0]):
        dst[i] = src[i]


@numba.njit(parallel=True, cache=True)
def _first_touch(a: np.ndarray, value: float) -> None:
    """Fill ``a`` in parallel so pages are mapped by the threads that will use them."""
    for i in numba.prange(a.shape[0]):
        a[i] = value


def measure_bandwidth(nbytes: int = 1 << 30, repetitions: int = 10) -> dict:
    """Best-of-``repetitions`` STREAM-copy bandwidth for two float64 arrays of ``nbytes`` each.

    Parameters
    ----------
    nbytes : size of *each* array in bytes (default 1 GiB; choose far above the L3 size).
    repetitions : timed repetitions after one untimed warm-up (which also excludes compilation).

    Returns
    -------
    dict: ``copy_gb_s`` (best, 1e9 bytes/s read + written, ordinary stores), ``copy_gb_s_median``,
    ``memcpy_gb_s`` (best, non-temporal ``memcpy``), ``array_bytes``, ``repetitions``.
    Uses ``numba.get_num_threads()`` threads.
    """
    n = max(1, nbytes // 8)
    src = np.empty(n, dtype=np.float64)
    dst = np.empty(n, dtype=np.float64)
    _first_touch(src, 1.0)
    _first_touch(dst, 0.0)
    moved = 2.0 * n * 8  # bytes read + bytes written per pass
    runs = {"copy": lambda: _copy_ordinary_stores(dst, src, 1.0),
            "memcpy": lambda: _copy_memcpy(dst, src)}
    results = {}
    for name, run in runs.items():
        run()  # warm-up: compilation or cache load
        times = []
        for _ in range(repetitions):
            t0 = time.perf_counter()
            run()
            times.append(time.perf_counter() - t0)
        results[f"{name}_gb_s"] = moved / min(times) / 1e9
        results[f"{name}_gb_s_median"] = moved / float(np.median(times)) / 1e9
    results["array_bytes"] = int(n * 8)
    results["repetitions"] = int(repetitions)
    return results


if __name__ == "__main__":
    import json

    print(json.dumps(measure_bandwidth(), indent=2))
