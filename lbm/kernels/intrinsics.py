"""LLVM-level helpers that numba does not provide, for the bulk kernels.

* :func:`stream_line`, :func:`fence`: non-temporal stores of whole 64-byte lines
  (see :mod:`lbm.kernels.stores`);
* :func:`prefetch`: a software prefetch, for the scattered loads of the platens' perimeter
  pass (:mod:`lbm.inplace_walls`);
* :func:`typed`: a constant in the floating type of an array or scalar, so that the same cell
  code computes in float32 for fp32 storage and in float64 for fp64 (a Python float literal
  would promote every float32 expression to float64).
"""

import platform

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload

#: bytes of one cache line (and of one streamed vector)
LINE_BYTES = 64
_X86 = platform.machine().lower() in ("x86_64", "amd64")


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
def fence(typingctx):
    """Store fence that also orders the weakly ordered non-temporal stores: ``sfence`` on x86-64
    (LLVM's ``fence seq_cst`` becomes a locked ``or`` there, which is not documented to drain
    them), ``fence seq_cst`` elsewhere."""
    sig = types.void()

    def codegen(context, builder, signature, args):
        if _X86:
            fn = builder.module.declare_intrinsic("llvm.x86.sse.sfence",
                                                  fnty=ir.FunctionType(ir.VoidType(), []))
            builder.call(fn, [])
        else:
            builder.fence("seq_cst")
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def prefetch(typingctx, arr, i):
    """Hint that ``arr.flat[i]`` will be read soon: ``llvm.prefetch`` (a read, kept in every
    cache level). ``arr`` a C-contiguous array, ``i`` a flat index; no bounds check, which a
    prefetch does not need (it never faults)."""
    if not (isinstance(arr, types.Array) and arr.layout == "C"
            and isinstance(i, types.Integer)):
        return None
    sig = types.void(arr, i)

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fn = builder.module.declare_intrinsic(
            "llvm.prefetch", [i8p], ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]))
        address = builder.bitcast(builder.gep(data, [args[1]]), i8p)
        builder.call(fn, [address, i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return sig, codegen


def typed(value, like):
    """``value`` converted to the floating type of ``like`` (an array or a scalar)."""
    return np.asarray(like).dtype.type(value)


@overload(typed, inline="always")
def _typed(value, like):
    kind = like.dtype if isinstance(like, types.Array) else like
    if kind == types.float32:
        return lambda value, like: np.float32(value)
    if kind == types.float64:
        return lambda value, like: np.float64(value)
    return None
