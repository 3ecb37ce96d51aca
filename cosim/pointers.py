"""numba intrinsics over raw addresses (int64), for the fused program (cosim.program):
memcpy, memset and an axpy loop on float64 data, and pointer casts for numba.carray.

The program holds its arrays by address: these move and combine their data without the
views (and the reference counts) that array slicing costs numba per operation.
"""
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

F8 = 8                          # bytes of a float64


@intrinsic
def copy_floats(typingctx, dst, src, n):
    """Copy n float64 from address src to address dst (memcpy; they must not overlap)."""
    def codegen(context, builder, signature, args):
        ptr = ir.DoubleType().as_pointer()
        cgutils.raw_memcpy(builder, builder.inttoptr(args[0], ptr),
                           builder.inttoptr(args[1], ptr), args[2], F8)
        return context.get_dummy_value()
    return types.void(dst, src, n), codegen


@intrinsic
def zero_floats(typingctx, dst, n):
    """Set n float64 at address dst to 0.0 (memset)."""
    def codegen(context, builder, signature, args):
        size = builder.mul(args[1], ir.Constant(args[1].type, F8))
        cgutils.memset(builder, builder.inttoptr(args[0], cgutils.voidptr_t), size, 0)
        return context.get_dummy_value()
    return types.void(dst, n), codegen


@intrinsic
def axpy(typingctx, a, src, dst, n):
    """dst[i] += a * src[i] for i < n, over float64 at addresses src and dst (a loop that
    LLVM vectorizes; numba's indexing of one array at two offsets did not)."""
    def codegen(context, builder, signature, args):
        ptr = ir.DoubleType().as_pointer()
        v, x, y = args[0], builder.inttoptr(args[1], ptr), builder.inttoptr(args[2], ptr)
        with cgutils.for_range(builder, args[3]) as loop:
            at = builder.gep(y, [loop.index])
            builder.store(builder.fadd(builder.load(at), builder.fmul(
                v, builder.load(builder.gep(x, [loop.index])))), at)
        return context.get_dummy_value()
    return types.void(a, src, dst, n), codegen


@intrinsic
def float_pointer(typingctx, addr):
    """The int64 address as a float64 pointer (for numba.carray)."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
    return types.CPointer(types.float64)(addr), codegen


@intrinsic
def int_pointer(typingctx, addr):
    """The int64 address as an int64 pointer (for numba.carray)."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
    return types.CPointer(types.int64)(addr), codegen


@intrinsic
def stack_floats(typingctx, n):
    """n float64 on the stack of the calling function, as a pointer; n a constant (a literal
    or a module's int): the data of a scratch array carray(stack_floats(n), n) with no heap
    allocation (numba's np.empty costs a malloc, a free and reference counts per call). It
    lives until that function returns."""
    if not isinstance(n, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        if not isinstance(args[0], ir.Constant):
            raise TypeError("stack_floats takes a constant size")
        return cgutils.alloca_once(builder, ir.DoubleType(), size=args[0].constant)
    return types.CPointer(types.float64)(n), codegen
