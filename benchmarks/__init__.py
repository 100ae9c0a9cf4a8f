"""Performance benchmarks for demlbm (not tests: they print JSON and assert nothing about time).

Modules
-------
bandwidth   numba ``prange`` STREAM-style copy: the machine's memory bandwidth, measured in the run.
lbmpy_peer  the peer: lbmpy 2.0 / pystencils 2.0 D3Q15 SRT and partially-saturated-cells kernels.
ours        our kernels (plain BGK and PSM, fp64/fp32) through ``lbm.solver.FluidSolver``.
packing     sphere packings used by the benchmarks (dense FCC bed, paper-like monolayer).
roofline    bytes per cell update and the roofline model.
machine     CPU model, SIMD width and LLVM target for the reports.
lbm_bench   ``demlbm bench lbm``: runs everything above in one process and prints the report.
"""
