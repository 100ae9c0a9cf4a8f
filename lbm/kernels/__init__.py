"""Numba kernels: plain functions over arrays, no objects (see :mod:`lbm.kernels.rows`).

Populations are stored *shifted*, ``ft_i = f_i - w_i`` (Lehmann 2022), in arrays
``f[q, z, y, x]`` (C order, x innermost) of float64 or float32; all arithmetic is float64.
"""

#: LLVM fast-math flags for every kernel: everything except ``nnan``/``ninf`` so that NaN
#: still propagates into the per-plane statistics used for instability detection.
FASTMATH = {"contract", "arcp", "reassoc", "nsz", "afn"}
