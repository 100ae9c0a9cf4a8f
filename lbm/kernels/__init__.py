"""Numba kernels: plain functions over arrays, no objects (see :mod:`lbm.kernels.rows`).

Populations are stored *shifted*, ``ft_i = f_i - w_i`` (Lehmann 2022), in arrays
``f[q, z, y, x]`` (C order, x innermost) of float64 or float32. The bulk kernels compute in the
storage type (float32 arithmetic for fp32 storage); the platen pass (:mod:`lbm.walls`) and the
force sums in float64.
"""

from contextlib import contextmanager

import llvmlite.binding as llvm

#: LLVM fast-math flags for every kernel: everything except ``nnan``/``ninf`` so that NaN
#: and inf still fail the comparisons of the instability check (:func:`lbm.kernels.rows.unstable`).
FASTMATH = {"contract", "arcp", "reassoc", "nsz", "afn"}

#: options of every jitted kernel function: the "python" error model would put a
#: ZeroDivisionError branch on ``1 / rho`` (an early exit that blocks vectorisation)
OPT = {"fastmath": FASTMATH, "error_model": "numpy"}
#: options of the row functions, which allocate nothing: compiled without numba's reference
#: counting, whose increfs/decrefs of the array arguments at every call are atomic
#: instructions, and each one waits for the pending non-temporal stores (lbm.kernels.stores)
ROW = {**OPT, "_nrt": False}


def _declare_noalias_option():
    """Let ``@njit(noalias=True)`` reach numba's compiler flag of that name (which declares
    every pointer argument of the function ``noalias``; numba sets it for its own ``prange``
    gufuncs but has no decorator option for it)."""
    from numba.core import cpu, options

    if not hasattr(cpu.CPUTargetOptions, "noalias"):
        cpu.CPUTargetOptions.noalias = options.TargetOptions.Mapping("noalias")


_declare_noalias_option()
#: options of row functions whose array arguments never overlap (:mod:`lbm.kernels.inplace`):
#: LLVM may then vectorise loads and stores to different arrays without run-time checks
NOALIAS = {**ROW, "noalias": True}

#: LLVM's machine scheduler (``-misched``) for the particle-free kernels
#: (:func:`lbm.kernels.inplace.inplace_fluid_step`, :func:`lbm.kernels.bgk.bgk_step`). The
#: default one (GenericScheduler) starts every BGK cell by loading its 15 populations and
#: keeps them live across the moments, spilling 36 vectors per loop iteration on AVX2 (16
#: registers); ``ilpmin`` schedules for register pressure (stack accesses per vector 118 ->
#: 78) and ran in-place BGK at 208^3 on 2 threads 1.34-1.50x faster in fp64 and 1.26-1.28x
#: in fp32, the pull BGK 1.13x and 1.36x (AMD znver3, one process per build). The PSM
#: kernels keep the default: in place it ran 6-7% slower with ``ilpmin``
#: (``docs/lbm-performance.md``, 2026-12-22, fifth session).
FLUID_SCHEDULER = "ilpmin"


@contextmanager
def machine_scheduler(name):
    """LLVM's machine scheduler set to ``name`` for what numba compiles inside the block
    (a process-wide LLVM option, read when machine code is generated; a kernel loaded from
    numba's cache is not compiled again), then back to the target's default."""
    llvm.set_option("", f"-misched={name}")
    try:
        yield
    finally:
        llvm.set_option("", "-misched=default")


def first_call_scheduled(kernel, scheduler=FLUID_SCHEDULER):
    """``kernel(f, ...)``, whose first call per type of ``f`` (the one that compiles it, or
    loads it from the cache) runs under :func:`machine_scheduler` ``(scheduler)``; setting the
    option costs some 40 us, 10% of a step of a 32^3 lattice, so later calls skip it."""
    compiled = set()

    def call(f, *args):
        if f.dtype in compiled:
            return kernel(f, *args)
        with machine_scheduler(scheduler):
            result = kernel(f, *args)
        compiled.add(f.dtype)
        return result

    return call
