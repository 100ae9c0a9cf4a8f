"""Non-temporal ("streaming") stores of whole 64-byte cache lines, for the bulk kernels.

A two-grid kernel that writes ``g`` with ordinary stores makes the memory system read every
line of ``g`` before it is overwritten (write-allocate): 360 B of traffic per fp64 D3Q15 update
instead of 240 B. A non-temporal store writes a full line without reading it. Numba has no
such store, so :func:`stream_line` emits it as LLVM IR: one aligned vector store of a line,
tagged ``!nontemporal`` (x86: ``vmovntpd`` / ``vmovntps``). Non-temporal stores are weakly
ordered: a thread issues :func:`sfence` after its last one, before the results are read by
another thread.

They only pay when the grid does not stay in the last-level cache (a non-temporal store evicts
the line): the kernels use them when ``g`` has at least :data:`STREAM_MIN_BYTES`.
"""

from llvmlite import ir
from numba import njit, types, uint64
from numba.extending import intrinsic

from lbm.kernels import FASTMATH

ROW = {"fastmath": FASTMATH, "error_model": "numpy", "_nrt": False}

#: bytes of one cache line (and of one streamed vector)
LINE_BYTES = 64
#: smallest population grid (bytes) written with streaming stores; twice the 32 MiB L3 of the
#: reference machine: below that, ``f`` and ``g`` may both stay in the cache
STREAM_MIN_BYTES = 1 << 26


@intrinsic
def stream_line(typingctx, dst, di, src, si):
    """``dst[di : di + L] = src[si : si + L]`` as one non-temporal line store (L = 64 B / item).

    ``dst`` and ``src`` are 1-D C arrays of float32/float64 (``src`` is converted to ``dst``'s
    type); ``&dst[di]`` must be 64-byte aligned, ``src`` needs no alignment; ``di``, ``si``
    unsigned (no bounds check, no wrap-around).
    """
    if not (isinstance(dst, types.Array) and isinstance(src, types.Array)
            and dst.dtype in (types.float32, types.float64)
            and src.dtype in (types.float32, types.float64)):
        return None
    sig = types.void(dst, di, src, si)

    def codegen(context, builder, signature, args):
        dty, _, sty, _ = signature.args
        dptr = context.make_array(dty)(context, builder, args[0]).data
        sptr = context.make_array(sty)(context, builder, args[2]).data
        dlt = context.get_data_type(dty.dtype)
        slt = context.get_data_type(sty.dtype)
        n = LINE_BYTES // context.get_abi_sizeof(dlt)
        sp = builder.bitcast(builder.gep(sptr, [args[3]]), ir.VectorType(slt, n).as_pointer())
        v = builder.load(sp, align=context.get_abi_sizeof(slt))
        if sty.dtype != dty.dtype:
            v = builder.fptrunc(v, ir.VectorType(dlt, n))
        dp = builder.bitcast(builder.gep(dptr, [args[1]]), ir.VectorType(dlt, n).as_pointer())
        st = builder.store(v, dp, align=LINE_BYTES)
        st.set_metadata("nontemporal", builder.module.add_metadata([ir.IntType(32)(1)]))
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def sfence(typingctx):
    """Store fence: orders this thread's earlier non-temporal stores before later stores."""
    sig = types.void()

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.x86.sse.sfence",
                                              fnty=ir.FunctionType(ir.VoidType(), []))
        builder.call(fn, [])
        return context.get_dummy_value()

    return sig, codegen


@njit(**ROW)
def line_offset(a):
    """Position of ``a[0]`` inside its 64-byte line, in elements."""
    return (a.ctypes.data % LINE_BYTES) // a.itemsize


@njit(**ROW)
def flush_rows(dst, off, pend, pnext):
    """Write the pending partial lines left by :func:`lbm.kernels.rows.store_block` with
    ordinary stores, then :func:`sfence`: once per thread, after its last row.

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
    sfence()
