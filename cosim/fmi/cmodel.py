"""The contract between a block that can give C code of itself and the FMU exporter.

A block returns a `CModel`: what the FMU offers (inputs, outputs, parameters,
states, event indicators, default experiment) and the C99 sources that
implement the model.  The sources define these four functions:

    void model_initial_state(const double *rp, const int *ip, double *x0);
    void model_derivatives(double t, const double *x, const double *u,
                           const double *rp, const int *ip, double *dx);
    void model_outputs(double t, const double *x, const double *u,
                       const double *rp, const int *ip, double *y);
    void model_event_indicators(double t, const double *x, const double *u,
                                const double *rp, const int *ip, double *z);

x: states in declared order; u: all inputs concatenated in declared order;
y: all outputs concatenated; rp: the real parameters flattened in declared
order; ip: the integer parameters in declared order, followed by the model's
integer modes (discrete states, `CModel.modes`); z: event indicators (the
function may do nothing when there are none).

A model with modes (e.g. stick/slip of Coulomb friction) also implements

    int model_event(double t, double *x, const double *u, const double *rp, int *ip);

called once the initial state is known and at every event (a sign change of an
event indicator): it updates the modes ip[n_integer_parameters + k] and may
change x; it returns 1 | 2 as the modes | the states changed (0: nothing); the
FMU calls it again until the modes settle.

A model with real discrete states (`CModel.discrete_states`, e.g. the held outputs of
a sampled block) or time events (`CModel.time_events`) finds them after its real
parameters, at rp[n_real_parameters + k], and implements

    double model_time_event(double t, int initial, double *x, const double *u, double *rp, int *ip);

called when the initial state is known (initial = 1: first set the discrete states'
start values) and at every event: it does what is due at t (sample hits) and returns
the time of its next time event (INFINITY: none); the FMU stops there (Model
Exchange: nextEventTime; Co-Simulation: an internal step ends there). Such a model
also implements model_event (which may do nothing).

A model may give its exact partials (`CModel.jacobian`):

    void model_jacobian(double t, const double *x, const double *u, const double *rp,
                        const int *ip, double *J);

into the zeroed J of (n_outputs + n_states) x (n_states + n_inputs), row-major, rows
[y, dx], columns [x, u] (the layout of the blocks' numba Jacobian kernels), within the
current modes. The FMU's directional derivatives and its Co-Simulation integrator then
use it; without it they take differences of model_outputs and model_derivatives.

The sources may `#include "model.h"`, which the exporter writes: it declares
these functions and holds `CModel.include`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.errors import CosimError, ParameterError

C_FUNCTIONS = ("model_initial_state", "model_derivatives", "model_outputs", "model_event_indicators",
               "model_event", "model_time_event", "model_jacobian")


@dataclass(frozen=True)
class Signal:
    """An input or output vector, exported as scalars `name[1]`..`name[size]` (`name` when size 1).

    depends_on: for an output, the scalar state and input names it depends on
    (None: every state and input).  Ignored for inputs.
    """
    name: str
    size: int = 1
    unit: str = "1"
    description: str = ""
    start: float = 0.0
    depends_on: tuple[str, ...] | None = None


@dataclass(frozen=True)
class RealParameter:
    """A real parameter (value in `unit`, SI); exported as `name[i]` when size > 1; tunable: it
    may change after initialization (event mode, between communication steps)."""
    name: str
    value: float | tuple[float, ...] | list[float]
    unit: str = "1"
    description: str = ""
    tunable: bool = False

    @property
    def values(self) -> tuple[float, ...]:
        return tuple(float(v) for v in np.atleast_1d(np.asarray(self.value, dtype=float)).ravel())

    @property
    def size(self) -> int:
        return len(self.values)


@dataclass(frozen=True)
class IntegerParameter:
    """An integer parameter (a mode switch); `allowed` maps each allowed value to its meaning."""
    name: str
    value: int
    description: str = ""
    allowed: dict[int, str] = field(default_factory=dict)


@dataclass(frozen=True)
class DefaultExperiment:
    """Default experiment of the FMU (s); tolerance is relative and is also the CS integrator's."""
    start: float = 0.0
    stop: float = 1.0
    step: float = 1e-3
    tolerance: float = 1e-6


@dataclass(frozen=True)
class CModel:
    """Everything the exporter needs to build an FMU of a model given in C.

    name: model identifier (a C identifier, also the binary's name).
    c_sources: (file name, text) pairs; `.c` files are compiled, others (headers) only shipped.
    states: scalar state names, e.g. "qa[1]"; the derivative of each is named "der(<state>)".
    modes: names of integer discrete states (start 0, set by model_event), e.g. "stick[1]".
    discrete_states: names of real discrete states (set by model_time_event).
    time_events: the sources implement model_time_event (and model_event).
    jacobian: the sources implement model_jacobian (exact partials).
    """
    name: str
    description: str
    c_sources: list[tuple[str, str]]
    include: str = ""
    inputs: list[Signal] = field(default_factory=list)
    outputs: list[Signal] = field(default_factory=list)
    real_parameters: list[RealParameter] = field(default_factory=list)
    integer_parameters: list[IntegerParameter] = field(default_factory=list)
    states: list[str] = field(default_factory=list)
    n_event_indicators: int = 0
    modes: list[str] = field(default_factory=list)
    default_experiment: DefaultExperiment = field(default_factory=DefaultExperiment)
    discrete_states: list[str] = field(default_factory=list)
    time_events: bool = False
    jacobian: bool = False

    def __post_init__(self):
        if not self.name.isidentifier():
            raise CosimError(f"CModel name {self.name!r} is not a C identifier")
        for p in self.integer_parameters:
            if p.allowed and p.value not in p.allowed:
                raise ParameterError(f"integer parameter {p.name} of {self.name}: value {p.value} "
                                 f"not among the allowed {sorted(p.allowed)}")
        if not any(fname.endswith(".c") for fname, _ in self.c_sources):
            raise CosimError(f"CModel {self.name} has no .c source")


def scalar_names(signal: Signal | RealParameter) -> list[str]:
    """The exported scalar names of a vector signal or parameter: `tau[1]`, `tau[2]`, ... (1-based);
    just `name` when the size is 1."""
    if signal.size == 1:
        return [signal.name]
    return [f"{signal.name}[{i + 1}]" for i in range(signal.size)]


BLOCK_FUNCTIONS = ("outputs", "derivatives", "zero_crossings", "event", "update", "initial", "next_event",
                   "jacobian")


@dataclass(frozen=True)
class CBlock:
    """A block's C fragment (blocks/c/block.h): what `c_code()` of a block returns for the
    diagram exporter (cosim/fmi/compose.py).

    prefix: the C functions are `<prefix>_<f>` for f in `functions` (of BLOCK_FUNCTIONS).
    sources: (file name, text) pairs; `.c` files are compiled (each once per FMU).
    dims: the sizes the functions read as n[], fixed at export.
    real_parameters, integer_parameters: the block's parameters as FMU parameters, in the
    order of p and ip; a sampled block has real parameters "period" and "offset" (s).
    state_names: its continuous states; n_discrete: its real discrete states;
    n_zero_crossings: its event indicators; modes: its integer discrete states (after ip).
    """
    prefix: str
    sources: tuple
    dims: tuple = ()
    real_parameters: tuple = ()
    integer_parameters: tuple = ()
    state_names: tuple = ()
    n_discrete: int = 0
    n_zero_crossings: int = 0
    modes: tuple = ()
    functions: tuple = ("outputs",)

    def __post_init__(self):
        unknown = set(self.functions) - set(BLOCK_FUNCTIONS)
        if "outputs" not in self.functions or unknown:
            raise CosimError(f"C fragment {self.prefix}: functions must include outputs, "
                             f"unknown: {sorted(unknown)}")
