"""`cosim precompile`: compile, once after installing, what every fused plan uses.

That is the interpreter of fused plans (cosim.program) and the C entry points of the
kernels of every registered block type (cosim.kernels) and of an FMU block's compiled path
(cosim.fmi.kernel; a Co-Simulation FMU's step and loops: cosim.fmi.segments), each block
type made with its
default parameters, in parallel processes, and the units of those blocks and COMMON_UNITS
(remembered by cosim.units, so that a run needs no pint); all of it lands in the on-disk
caches, so a first `cosim run` only loads. A kernel that a non-default configuration
chooses (or a block type added later) compiles on its first use, once.
"""
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor


# units a diagram commonly writes its parameters in, beside the blocks' own
COMMON_UNITS = ("1", "deg", "rad", "rev", "rpm", "deg/s", "rad/s", "rad/s2", "deg/s2", "s", "ms",
                "us", "min", "h", "Hz", "m", "mm", "cm", "km", "m/s", "m/s2", "mm/s", "cm/s",
                "km/h", "kg", "g", "kg.m2", "N", "N.m", "N.m/rad", "N.m.s/rad", "Pa", "kPa",
                "bar", "W", "kW", "J", "V", "A", "mA", "Ohm", "K", "degC")


def library_kernels():
    """({(module, name, matrix)} of the kernels of every block type made with its defaults,
    the names of the types that could not be made so or have no kernel)."""
    from . import registry
    refs, without = set(), []
    names = sorted(set(registry.BUILTIN) | set(registry.entry_points()))
    for name in names:
        try:
            kernel = registry.resolve(name)("probe")._kernel
        except Exception:          # noqa: BLE001 (a type that needs parameters: FMU, HIL, ...)
            kernel = None
        if kernel is None:
            without.append(name)
            continue
        for fn, matrix in ((kernel.output, False), (kernel.derivative, False),
                           (kernel.jacobian, True)):
            if fn is not None:
                refs.add((fn.py_func.__module__, fn.py_func.__qualname__, matrix))
    from .fmi import kernel as fmikernel      # an FMU block's (it needs a file to be made)
    refs |= {(fn.py_func.__module__, fn.py_func.__qualname__, matrix)
             for fn, matrix in fmikernel.KERNELS}
    return refs, names, without


def _compile_kernel(ref):
    """In a worker: the entry point of one kernel (compiled, or loaded when cached)."""
    import importlib

    from . import kernels
    module, name, matrix = ref
    kernels.address(getattr(importlib.import_module(module), name), matrix)
    return ref


def compile_interpreter():
    """Run each function of cosim.program once on a small fused plan (an integrator loop):
    outputs, rhs and Jacobian from Python, then a run in odeint's loop with outputs on a
    grid (banded or dense Jacobians are one compile: `banded` is a run-time flag) and in
    CVODE's (cosim.cvode_loop), then the parameters read again as a plan reused by the next
    run."""
    from .diagram import Diagram
    from .plan import Plan
    from .registry import resolve
    from .simulate import simulate
    d = Diagram("precompile")
    d.add(resolve("Step")("step", step_time=0.5))
    d.add(resolve("Sum")("sum", signs="+-"))
    d.add(resolve("Integrator")("integrator"))
    d.add(resolve("Gain")("gain", k=2.0))
    for src, dst in (("step.y", "sum.u1"), ("gain.y", "sum.u2"), ("sum.y", "integrator.u"),
                     ("integrator.y", "gain.u")):
        d.connect(src, dst)
    plan = Plan(d, fast=True)
    plan.fused.outputs(0.0, plan.x0)
    plan.rhs(0.0, plan.x0)
    plan.jacobian(0.0, plan.x0)
    simulate(d, 1.0, plan=plan, solver="LSODA", output_interval=0.1)
    simulate(d, 1.0, plan=plan, solver="CVODE", output_interval=0.1)   # cosim.cvode's callbacks
    plan.reread_parameters()        # as a run again of the same plan does (and a live session)
    from .fmi import kernel as fmikernel
    fmikernel.compile_indicators()  # what an FMU block calls from Python
    from .fmi import segments
    segments.compile_loops(plan)    # a Co-Simulation FMU's compiled step and loops


def precompile(workers=None, report=print):
    """Compile the interpreter and the library's kernels (workers: processes, default: the
    machine's cores). Returns the number of kernels."""
    if workers is not None and workers < 1:
        from .errors import CosimError
        raise CosimError(f"precompile: --workers must be at least 1, got {workers}")
    start = time.perf_counter()
    refs, names, without = library_kernels()      # the blocks' units are resolved on the way
    from . import units
    for unit in COMMON_UNITS:
        units.info(unit)
    workers = workers or os.cpu_count() or 1
    spawn = multiprocessing.get_context("spawn")     # fresh processes: no forked numba state
    with ProcessPoolExecutor(max_workers=workers, mp_context=spawn) as pool:
        interpreter = pool.submit(compile_interpreter)
        count = sum(1 for _ in pool.map(_compile_kernel, sorted(refs)))
        interpreter.result()
    report(f"compiled the fused-plan interpreter and {count} kernels of "
           f"{len(names) - len(without)} block types in {time.perf_counter() - start:.1f} s "
           f"with {workers} processes (no kernel at default settings: "
           f"{', '.join(without) or 'none'})")
    return count


def register(sub):
    """The `cosim precompile` command."""
    p = sub.add_parser("precompile", help="compile the block library's kernels into the cache "
                                          "(once after installing: first runs then only load)")
    p.add_argument("--workers", type=int, help="processes (default: one per core)")
    p.set_defaults(handler=lambda args: precompile(args.workers) and 0)
