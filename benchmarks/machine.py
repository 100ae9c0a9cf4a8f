"""What the benchmark reports say about the CPU: model, SIMD width, and the CPU the kernels are
compiled for. Runs on machines with different SIMD widths are not comparable: the 2-core
"AMD EPYC" of 2026-12-13 had AVX-512, the one of 2026-12-17 only AVX2 (LLVM: znver3), where
the in-place fp32 BGK ran at 180-280 MLUPS against 300-335 in the bench runs of 2026-12-13."""

from __future__ import annotations

import platform


def cpuinfo_field(name: str) -> str | None:
    """The value of the first ``name`` line of /proc/cpuinfo (Linux), else None."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.split(":", 1)[0].strip() == name:
                    return line.split(":", 1)[1].strip()
    except FileNotFoundError:
        pass
    return None


def cpu_model() -> str:
    """CPU model name, else ``platform.machine()``."""
    return cpuinfo_field("model name") or platform.machine()


def simd() -> str:
    """Widest x86 vector extension of this CPU: "avx512f", "avx2" or "none" (of those two)."""
    flags = set((cpuinfo_field("flags") or "").split())
    for ext in ("avx512f", "avx2"):
        if ext in flags:
            return ext
    return "none"


def llvm_cpu() -> str:
    """The CPU LLVM (and so numba) compiles our kernels for."""
    import llvmlite.binding as llvm

    return llvm.get_host_cpu_name()
