"""The FMU block: an FMU (FMI 2.0 or 3.0) in a diagram, run through fmpy.

Model Exchange: the FMU's continuous states join the diagram's state vector and the
diagram's solver integrates them.  Its event indicators are the block's zero
crossings, plus one more that changes sign at the FMU's next time event (the
integration also stops there); an event (state, time or step event) runs the FMI
event iteration and may reset the states.
Co-Simulation: the block is sampled every `step` seconds; at each hit its outputs are
the FMU's current outputs, then the inputs are set and `doStep(t, step)` advances it.

Inputs and parameters are set during the initialization: the engine computes the
inputs at t0, then calls `leave_initialization`, which sets them and exits
initialization mode (outputs read before that come from initialization mode).
Model Exchange sets discrete inputs (Integer, Boolean, discrete Real) only in event
mode: a change of one is an event at that time (the time indicator turns positive).  An FMU asking to terminate (doStep Discard + fmi2Terminated,
FMI 3 terminateSimulation, terminateSimulation in the event info or from
completedIntegratorStep) ends the run normally at that time (cosim.errors.Terminate).

The FMU is instantiated with debug logging on, so that it reports the cause of a
failing call (some FMUs, PythonFMU's among them, report nothing otherwise); its
warnings and errors go to the `cosim` logger, its other messages too when `logging`
is true.  The last messages are quoted in the error raised for a failed call.

In a fused plan a Model-Exchange FMU's outputs, derivatives and Jacobian are called from
compiled code through the FMU's function pointers (cosim.fmi.kernel); its events take the
fmpy calls below, on the same instance.
"""
import ctypes
import logging
import weakref
from collections import deque

import fmpy
import numpy as np
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave

from cosim.block import Block, Continuous, Discrete, Param, port_slices
from cosim.errors import Terminate

from . import costep, description, kernel as fmikernel, variables as fmivars
from .errors import FMUError
from .structure import initial_feedthrough
from .unpack import check_binary, unpack

log = logging.getLogger("cosim")

_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_DOUBLES = ctypes.POINTER(ctypes.c_double)


class FMU(Block):
    """An FMU as a block: ports named as the FMU names its variables (quoted where not plain: c.'der(x)')."""

    params = {
        "path": Param("", kind="path", doc="the .fmu file (relative to the diagram file)"),
        "interface": Param("auto", kind="choice", choices=("auto", "me", "cs"),
                           doc="Model Exchange, Co-Simulation, or auto (Co-Simulation if the "
                               "FMU offers it, else Model Exchange)"),
        "step": Param(0.0, "s", "communication step of Co-Simulation (0: the step size of "
                      "the FMU's default experiment)", min=0.0),
        "start": Param({}, kind="any", doc="start values by variable name, e.g. "
                       "{k = 2.0, \"b\" = [1.0, 0.5], x0 = {value = 10, unit = \"deg\"}}"),
        "instance": Param("", kind="str", doc="instance name ('' = the block's name)"),
        "logging": Param(False, kind="bool", doc="log every FMU message, not only its "
                         "warnings and errors"),
        "coupling": Param("", kind="choice", choices=("", "explicit", "implicit"),
                          doc="Co-Simulation coupling of this FMU ('': the diagram's "
                              "[simulation] coupling)"),
        "extrapolation": Param("", kind="choice", choices=("", "constant", "linear", "quadratic"),
                               doc="Co-Simulation output extrapolation ('': the diagram's)"),
        "vectors": Param(True, kind="bool", doc="group x[1]..x[n] into one vector port x where "
                         "the elements agree (false: a port per element)"),
        "validate": Param(True, kind="bool", doc="check modelDescription.xml against the FMI "
                          "schema and rules (problems are warnings)"),
        "compiled": Param(True, kind="bool", doc="call the FMU from compiled code (Model "
                          "Exchange: in a fused plan; false: through fmpy from Python)"),
    }
    tolerance = None        # the run's rtol, given to a Co-Simulation FMU (see experiment)

    def setup(self):
        self.where = f"block '{self.name}' (FMU '{self.path}')"
        self.md = description.read(self.path, self.where, self.validate)
        self.fmi = self.md.fmiMajorVersion
        self.kind = self._choose_interface()
        self.model_identifier = (self.md.modelExchange if self.kind == "me"
                                 else self.md.coSimulation).modelIdentifier
        check_binary(self.path, self.fmi, self.model_identifier, self.where)
        fmivars.size_arrays(self.md, self.start, self.where)
        self.ports = fmivars.Ports(self.md, self.where, description.Units(self.md, self.where),
                                   self.vectors)
        self.input_specs, self.output_specs = self.ports.inputs, list(self.ports.outputs)
        for spec in self.input_specs:
            self.add_input(spec.name, spec.size, spec.unit, dtype=spec.dtype, doc=spec.description)
        feeds = fmivars.feedthrough(self.md, self.output_specs, self.input_specs)
        for spec, feed in zip(self.output_specs, feeds):
            self.add_output(spec.name, spec.size, spec.unit, dtype=spec.dtype,
                            feedthrough=feed if self.kind == "me" else (), doc=spec.description)
        self.start_values = fmivars.start_values(self.md, self.start, self.where)
        in_vars = [v for s in self.input_specs for v in s.variables]
        self._inputs = _Values(in_vars, self.fmi)
        if self.kind == "me":     # set in continuous-time mode / only in event mode
            self._cont_in = _Values(in_vars, self.fmi, lambda v: not fmivars.is_discrete(v))
            self._disc_in = _Values(in_vars, self.fmi, fmivars.is_discrete)
        self._output_values()
        for port, values in zip(self.inputs, fmivars.input_starts(self.input_specs,
                                                                  self.start_values, self.fmi)):
            port.start = values
        self._archive = self._unzipdir = None
        kept = _take_loaded(self)                                 # a new setup: a new load
        if kept is not None:
            kept.freeLibrary()
        self._instance = None
        self._initializing = False
        self._compiled, self._fast, self._cs = None, False, None
        if self.kind == "me":
            self.nx = self.md.numberOfContinuousStates
            self.nz = self.md.numberOfEventIndicators
            self.sample_time = Continuous()
            names = [u.variable.derivative.name if u.variable.derivative is not None
                     else f"x[{i + 1}]" for i, u in enumerate(self.md.derivatives)]
            x0 = self._probe_initial_states()
            self.add_states(self.nx, x0, names if len(names) == self.nx else None)
            me = self.md.modelExchange
            # fmpy reads FMI 2's completedIntegratorStepNotNeeded into this one too
            self.needs_step_call = bool(me.needsCompletedIntegratorStep)
            self.wants_step_completed = self.needs_step_call
            # + the time-event indicator, unless the FMU can have no event: no event
            # indicator, no discrete input, no step event, no time event after initialization
            self.eventless = not (self.nz or self._disc_in.size or self.needs_step_call
                                  or self.next_event is not None)
            self.n_zero_crossings = self.nz + (0 if self.eventless else 1)
        else:
            step = self.step
            if step == 0:
                default = self.md.defaultExperiment
                step = float(default.stepSize) if default and default.stepSize else 0.0
            if not step > 0:
                raise FMUError(f"{self.where}: set parameter 'step' (the communication step, s); "
                               f"the FMU gives no default step size")
            self.h = step
            self.sample_time = Discrete(step)
            self.wants_step_completed = False

    def _output_values(self):
        self._outputs = _Values([v for s in self.output_specs for v in s.variables], self.fmi)
        self._out_slices = port_slices([s.size for s in self.output_specs])
        self._output_slices = self._out_slices

    def port_named(self, name, kind):
        """(port, element or None) of an alias of an input or output; for kind "output" also
        any other variable (state, derivative, local, parameter) by its name, as a new
        output port read like the others (before the run: its ports are fixed then)."""
        found = self.ports.find(name, kind)
        if found is not None:
            spec, element = found
            ports = self.inputs if kind == "input" else self.outputs
            return next(p for p in ports if p.name == spec.name), element
        if kind != "output" or self._instance is not None:
            return None
        spec = self.ports.observe(name)
        if spec is None:
            return None
        if spec not in self.output_specs:
            state = self.ports.is_state(spec)
            feed = () if self.kind == "cs" or state else tuple(p.name for p in self.inputs)
            self.output_specs.append(spec)
            self.add_output(spec.name, spec.size, spec.unit, dtype=spec.dtype, feedthrough=feed,
                            doc=spec.description)
            self._output_values()
            self._kernel = self.kernel()            # the compiled path reads the new port too
        return self.output_port(spec.name), None

    def _choose_interface(self):
        offers = [k for k, attr in (("me", "modelExchange"), ("cs", "coSimulation"))
                  if getattr(self.md, attr) is not None]
        if self.interface == "auto":
            if not offers:
                raise FMUError(f"{self.where}: the FMU offers neither Model Exchange nor "
                               f"Co-Simulation")
            return "cs" if "cs" in offers else "me"
        if self.interface not in offers:
            names = {"me": "Model Exchange", "cs": "Co-Simulation"}
            raise FMUError(f"{self.where}: the FMU does not offer {names[self.interface]} "
                           f"(it offers: {', '.join(names[k] for k in offers) or 'none'})")
        return self.interface

    # -- life cycle -------------------------------------------------------------------------
    def _unzipped(self):
        """The folder of the unpacked FMU (cosim.fmi.unpack), removed with the block."""
        if self._unzipdir is None:
            self._archive = unpack(self.path, self.fmi, self.model_identifier, self.where)
            self._unzipdir = self._archive.folder
        return self._unzipdir

    def kernel(self):
        """The compiled kernels of a Model-Exchange FMU (cosim.fmi.kernel), or None; a
        Co-Simulation FMU's compiled step (cosim.fmi.costep) is kept in _cs."""
        if self.kind == "cs":
            self.path_reason = costep.reason(self)
            self._cs = None if self.path_reason else costep.CompiledCS(self)
            return None
        self.path_reason = ("parameter compiled = false" if not self.compiled
                            else fmikernel.reason(self))
        if self.path_reason:
            return None
        self._compiled = fmikernel.CompiledME(self)
        return self._compiled.kernel()

    def call_path(self, fused):
        """Take the compiled path when the run's plan is fused and the block has kernels
        (the event indicators then come from them too); returns 'compiled', or 'fmpy
        (why)'. A Co-Simulation FMU's step is compiled in any plan."""
        if self.kind == "cs":
            return "compiled" if self._cs is not None else f"fmpy ({self.path_reason})"
        self._fast = self._compiled is not None and fused
        if self._fast:
            return "compiled"
        return f"fmpy ({self.path_reason or 'the plan is not fused'})"

    def jacobian_source(self):
        """On the compiled path, where the plan's Jacobian columns of this FMU come from:
        'directional derivatives' (the FMU's) or 'differences'; None off that path."""
        if not self._fast:
            return None
        return "differences" if self._compiled.directional is None else "directional derivatives"

    def compiled_events(self):
        """(kernel parameters, event indicators, completedIntegratorStep's address or 0)
        of the compiled path, for a solver that calls them from compiled code
        (cosim.cvode_loop); None off that path."""
        if not self._fast or self._initializing:
            return None
        step = 0
        if self.needs_step_call:
            fn = self._running().fmu._functions.get(f"fmi{self.fmi}CompletedIntegratorStep")
            step = ctypes.cast(fn, ctypes.c_void_p).value if fn is not None else 0
            if not step:
                return None
        return self._compiled.params, self.nz, step

    def _compiled_failed(self, call, status):
        """A call of the compiled kernels failed: the FMUError of today's path."""
        inst = self._running()
        inst.failed = "fatal" if status == 4 or inst.failed == "fatal" else "error"
        raise FMUError(f"{self.where}: {call} failed with status {_STATUS[status]}"
                       f"{inst._last_message()}")

    def _drop_unzipped(self):
        """Remove the unpacked folder (a failed load leaves none behind)."""
        archive, self._archive, self._unzipdir = self._archive, None, None
        if archive is not None:
            archive.cleanup()

    def _start_instance(self, t0, leave=True):
        """Instantiate, set the start values, enter the initialization (leave it too)."""
        try:
            inst = _Instance(self, self._unzipped())
        except BaseException:
            if self._instance is None:
                self._drop_unzipped()
            raise
        try:
            if self._compiled is not None:
                self._compiled.bind(inst.fmu)
            if self._cs is not None:
                self._cs.bind(inst.fmu)
            inst.initialize(t0, self.start_values, self.tolerance)
            if leave:
                self._leave_initialization(inst)
        except BaseException:
            inst.close(after_error=True)
            if self._instance is None:
                self._drop_unzipped()
            raise
        return inst

    def _leave_initialization(self, inst, flat=None):
        """Set the inputs (if given), exit initialization mode; ME: event iteration, states."""
        if flat is not None:
            self._inputs.set(inst, flat)
        inst.call("exitInitializationMode", inst.fmu.exitInitializationMode)
        inst.initialized = True
        self._initializing = False
        if self.kind == "me":
            self.next_event = inst.event_iteration()
            if self.next_event is not None and getattr(self, "eventless", False):
                raise FMUError(f"{self.where}: the FMU set a time event at t = "
                               f"{self.next_event:.6g} s in its initialization with the "
                               f"diagram's inputs, but none with its start values (the "
                               f"block was made without event handling)")
            inst.call("enterContinuousTimeMode", inst.fmu.enterContinuousTimeMode)
            self._disc_set = None if flat is None else self._disc_in.pick(flat)
            self.x0 = inst.get_states(self.nx)
            if self._compiled is not None:
                self._compiled.mode(fmikernel.CONTINUOUS)

    def _probe_initial_states(self):
        """The FMU's initial continuous states: one initialization with the start values."""
        inst = self._start_instance(0.0)
        try:
            return inst.get_states(self.nx)
        finally:
            inst.close()

    def experiment(self, t_start, t_end, rtol):
        """The run's start, stop time (s) and relative tolerance, for setupExperiment (FMI 3:
        enterInitializationMode).  A Co-Simulation FMU gets a tolerance, as fmpy gives its
        relative_tolerance: the run's rtol, or its DefaultExperiment's tolerance where that
        is tighter (the run's default rtol does not loosen the FMU's own)."""
        default = self.md.defaultExperiment
        own = float(default.tolerance) if default is not None and default.tolerance else rtol
        self.tolerance = min(rtol, own) if self.kind == "cs" else None

    def initialize(self, t0):
        self._last = None
        self._pending = False
        self._instance = self._start_instance(t0, leave=False)
        self._initializing = True
        self.next_event = None
        if self.kind == "cs":
            self._y = self._outputs.get(self._instance)

    def leave_initialization(self, t0, u):
        """The diagram computed the inputs at t0: set them and leave initialization mode
        (the engine calls this before its first major step; x0 may change)."""
        if self._initializing:
            self._leave_initialization(self._running(), _flat(u))
            if self.kind == "cs":
                self._y = self._outputs.get(self._instance)

    def finalize(self):
        inst, self._instance = self._instance, None
        if self._compiled is not None:
            self._compiled.mode(fmikernel.STOPPED)
        if inst is not None:
            inst.close()

    # -- Model Exchange ---------------------------------------------------------------------
    def _set(self, t, x, u):
        """Give the FMU time, states and continuous inputs (skipped when they did not
        change); a changed discrete input is left pending for the event at t."""
        inst = self._running()
        flat = _flat(u)
        if self._initializing:
            self._leave_initialization(inst, flat)
        x = np.ascontiguousarray(x, dtype=float)
        last, compiled = self._last, self._compiled
        if last is not None and (compiled is None or compiled.python_set()) and last[0] == t \
                and np.array_equal(last[1], x) and np.array_equal(last[2], flat):
            return inst
        inst.call("setTime", inst.fmu.setTime, t)
        if self.nx:
            inst.call("setContinuousStates", inst.fmu.setContinuousStates,
                      x.ctypes.data_as(_DOUBLES), self.nx)
        self._cont_in.set(inst, flat)
        self._update_pending(flat)
        self._last = (t, x.copy(), flat.copy())
        if compiled is not None:
            compiled.set_by_python()
        return inst

    def _update_pending(self, flat):
        self._pending = self._disc_set is None or not np.array_equal(self._disc_in.pick(flat),
                                                                     self._disc_set)
        self._pending &= self._disc_in.size > 0

    def output(self, t, x, d, u):
        if self._initializing:          # inputs set, outputs of initialization mode
            inst = self._running()
            self._inputs.set(inst, _flat(u))
            y = self._outputs.get(inst)
            if self.kind == "cs":
                self._y = y
        elif self.kind == "cs":
            y = self._y
        else:
            y = self._outputs.get(self._set(t, x, u))
        return tuple(y[s].copy() for s in self._out_slices)

    def derivative(self, t, x, d, u):
        inst = self._set(t, x, u)
        dx = np.empty(self.nx)
        get = inst.fmu.getDerivatives if self.fmi == 2 else inst.fmu.getContinuousStateDerivatives
        inst.call("getDerivatives", get, dx.ctypes.data_as(_DOUBLES), self.nx)
        return dx

    def zero_crossings(self, t, x, d, u):
        z = np.empty(self.n_zero_crossings)
        if self._fast and not self._initializing:        # the compiled kernels' run
            flat = _flat(u)
            self._compiled.event_indicators(t, x, flat, z[:self.nz])
            self._update_pending(flat)
        else:
            inst = self._set(t, x, u)
            if self.nz:
                inst.call("getEventIndicators", inst.fmu.getEventIndicators,
                          z.ctypes.data_as(_DOUBLES), self.nz)
        if not self.eventless:
            z[self.nz] = 1.0 if self._pending else self._time_indicator(t)
        return z

    def _time_indicator(self, t):
        """Negative before the next time event T, positive from T to T + delta, negative after.

        The integration stops at T (next_time_event), where the engine may evaluate the
        indicators just left of T; so the sign change is seen on the step that ends at T or
        on the first step after it, and the event runs at a time >= T either way."""
        when = self.next_event
        if when is None:
            return -1.0
        if t < when:
            return t - when
        return when + 1e-12 * max(1.0, abs(when)) - t

    def on_event(self, t, x, d, u):
        inst = self._set(t, x, u)
        inst.call("enterEventMode", inst.fmu.enterEventMode)
        flat = _flat(u)
        self._disc_in.set(inst, flat)
        self._disc_set, self._pending = self._disc_in.pick(flat), False
        self.next_event = inst.event_iteration(t)
        inst.call("enterContinuousTimeMode", inst.fmu.enterContinuousTimeMode)
        if inst.states_changed:
            x = inst.get_states(self.nx)
        self._last = None
        if self._compiled is not None:
            self._compiled.mode(fmikernel.CONTINUOUS)
        return x, d

    def next_time_event(self, t):
        if self.kind == "me" and self.next_event is not None and self.next_event > t:
            return self.next_event
        return np.inf

    def step_completed(self, t, x, d, u):
        if self.kind != "me" or not self.needs_step_call:
            return False
        inst = self._set(t, x, u)
        enter, terminate = inst.call("completedIntegratorStep", inst.fmu.completedIntegratorStep)
        if terminate:
            raise Terminate(f"{self.where}: the FMU ended the simulation at t = {t:.6g} s "
                            f"(completedIntegratorStep)", self, t, t)
        return bool(enter)

    # -- Co-Simulation ----------------------------------------------------------------------
    def update(self, t, x, d, u):
        inst = self._running()
        flat = _flat(u)
        if self._initializing:
            self._leave_initialization(inst, flat)
        if self._cs is not None:
            self._stepped(t, self._cs.run_step(inst, t, self.h, flat))
            return d
        self._inputs.set(inst, flat)
        end = inst.do_step(t, self.h)
        self._y = self._outputs.get(inst)
        if end is not None:
            raise Terminate(f"{self.where}: the FMU ended the simulation at t = {end:.6g} s "
                            f"(doStep from t = {t:.6g} s)", self, t, end)
        return d

    def _stepped(self, t, end):
        """After the compiled step from t: its outputs held; Terminate when the FMU asked to
        end the simulation at `end` (s)."""
        self._y = self._cs.y.copy()
        if end is not None:
            raise Terminate(f"{self.where}: the FMU ended the simulation at t = {end:.6g} s "
                            f"(doStep from t = {t:.6g} s)", self, t, end)

    @classmethod
    def hit_loop(cls, run):
        """The compiled loop over a run's sample hits where its plan has compiled
        Co-Simulation FMUs alone (cosim.fmi.hits), or None (the engine asks each block type)."""
        from . import hits
        return hits.hit_loop(run)

    @classmethod
    def segment_loop(cls, run, method):
        """The compiled loop over a run's intervals (RK45 or Rodas3 over the fused program) and the
        hits of its compiled Co-Simulation FMUs (cosim.fmi.segments), or None."""
        from . import segments
        return segments.segment_loop(run, method)

    @classmethod
    def takes_segments(cls, run):
        """True where the run's plan can run in that loop (Rodas3's condition), else None."""
        from . import segments
        return True if segments.takes_segments(run) else None

    # -- Co-Simulation master (cosim.fmi.master) -------------------------------------------
    @classmethod
    def master_run(cls, plan, t_end, coupling, **options):
        """The Co-Simulation master's run of the plan where a coupling asks for one, or None
        (the engine asks each block type of a plan)."""
        from . import master
        if not master.wanted(plan, coupling):
            return None
        return master.MasterRun(plan, t_end, master.parse(coupling), **options)

    def cs_capabilities(self):
        """What the FMU offers a master: state get/set, input interpolation, variable steps."""
        cs = self.md.coSimulation
        return {"state": bool(cs.canGetAndSetFMUstate),
                "interpolate": self.fmi == 2 and bool(cs.canInterpolateInputs),
                "variable_step": bool(cs.canHandleVariableCommunicationStepSize)}

    def initial_feedthrough(self):
        """Per output port, the input ports it depends on in initialization mode."""
        return [initial_feedthrough(self.md, s, self.input_specs) for s in self.output_specs]

    def cs_outputs(self):
        """The FMU's outputs at its current communication point, concatenated."""
        return self._y

    def cs_feedthrough(self):
        """True when some output depends directly on an input (the ModelStructure)."""
        return any(fmivars.feedthrough(self.md, self.output_specs, self.input_specs))

    def cs_read(self, u):
        """Set the inputs u at the current communication point; returns the outputs then."""
        inst = self._running()
        self._inputs.set(inst, u)
        self._y = self._outputs.get(inst)
        return self._y

    def get_fmu_state(self):
        inst = self._running()
        return inst.call("getFMUstate", inst.fmu.getFMUState)

    def set_fmu_state(self, state):
        inst = self._running()
        inst.call("setFMUstate", inst.fmu.setFMUState, state)

    def free_fmu_state(self, state):
        inst = self._running()
        inst.call("freeFMUstate", inst.fmu.freeFMUState, state)

    def do_step(self, t, h, u, du=None):
        """Inputs u (and du, the first derivatives of the Real ones, per s), doStep(t, h) with
        a state set back allowed; returns the outputs at t + h."""
        inst = self._running()
        if self._cs is not None and du is None:
            self._cs.run_step(inst, t, h, np.ascontiguousarray(u, dtype=float), master=True)
            self._y = self._cs.y.copy()
            return self._y
        self._inputs.set(inst, u)
        if du is not None:
            self._inputs.set_derivatives(inst, du)
        status = inst.call(f"doStep(t = {t:.6g} s, h = {h:.6g} s)", inst.fmu.doStep, t, h, False)
        if self.fmi == 3 and status[1]:
            raise FMUError(f"{self.where}: the FMU asked to end the simulation at "
                           f"t = {t + h:.6g} s")
        self._y = self._outputs.get(inst)
        return self._y

    def _running(self):
        if self._instance is None:
            raise FMUError(f"{self.where}: the FMU is not initialized (call initialize first)")
        return self._instance


class _Instance:
    """One instantiated FMU: FMI 2/3 differences, log capture, failed calls as FMUError."""

    def __init__(self, block, unzipdir):
        self.block = block
        self.where = block.where
        self.fmi, self.kind = block.fmi, block.kind
        self.messages = deque(maxlen=8)
        self.forward_all = block.logging
        self.failed = None           # None, "error" or "fatal": the worst failed call
        self.initialized = False
        self.states_changed = False
        md = block.md
        classes = {(2, "me"): FMU2Model, (2, "cs"): FMU2Slave,
                   (3, "me"): FMU3Model, (3, "cs"): FMU3Slave}
        name = block.instance or block.name
        loaded = _take_loaded(block)
        try:       # the library its last healthy instance left loaded (fmpy's load: ~7 ms)
            self.fmu = loaded or classes[(self.fmi, self.kind)](
                guid=md.guid, modelIdentifier=block.model_identifier, unzipDirectory=unzipdir,
                instanceName=name)
        except Exception as exc:
            raise FMUError(f"{self.where}: cannot load its binary ({exc})") from None
        try:
            if self.fmi == 2:
                self.callbacks = _fmi2_callbacks(self)
                self.fmu.instantiate(callbacks=self.callbacks, loggingOn=True)
            else:
                self.fmu.instantiate(loggingOn=True, logMessage=self._log3)
        except Exception:
            self.fmu.freeLibrary()
            raise FMUError(f"{self.where}: instantiate failed{self._last_message()}") from None

    # -- logging ----------------------------------------------------------------------------
    def _log3(self, env, status, category, message):
        self._record(status, category, message)

    def _record(self, status, category, message):
        try:
            text = "; ".join(line.strip() for line in (message or b"").decode("utf-8", "replace").splitlines() if line.strip())
            label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
            self.messages.append(text)
            if status >= 1:
                log.warning("%s: FMU %s: %s", self.where, label, text)
            elif self.forward_all:
                log.info("%s: FMU: %s", self.where, text)
        except Exception:       # a logger callback must never raise into the FMU
            pass

    def _last_message(self):
        return f": {self.messages[-1]}" if self.messages else " (the FMU logged no message)"

    # -- calls ------------------------------------------------------------------------------
    def call(self, what, fn, *args):
        """fn(*args); a failing FMI call becomes an FMUError quoting the FMU's last message."""
        try:
            return fn(*args)
        except Exception as exc:
            status = getattr(exc, "status", None)
            self.failed = "fatal" if status == 4 or self.failed == "fatal" else "error"
            label = f" with status {_STATUS[status]}" if isinstance(status, int) \
                and 0 <= status < len(_STATUS) else ""
            detail = self._last_message() if self.messages or status is not None else f" ({exc})"
            raise FMUError(f"{self.where}: {what} failed{label}{detail}") from None

    def initialize(self, t0, start_values, tolerance=None):
        fmu = self.fmu
        if self.fmi == 2:
            self.call("setupExperiment", fmu.setupExperiment, tolerance, t0)
        structural = [(v, x) for v, x in start_values if v.causality == "structuralParameter"]
        if structural:                       # FMI 3: set in configuration mode
            self.call("enterConfigurationMode", fmu.enterConfigurationMode)
            self._set_values(structural)
            self.call("exitConfigurationMode", fmu.exitConfigurationMode)
        self._set_values([(v, x) for v, x in start_values if v.causality != "structuralParameter"])
        if self.fmi == 2:
            self.call("enterInitializationMode", fmu.enterInitializationMode)
        else:
            self.call("enterInitializationMode", fmu.enterInitializationMode, tolerance, t0)

    def _set_values(self, pairs):
        for variable, value in pairs:
            setter = getattr(self.fmu, "set" + _accessor(variable.type, self.fmi))
            self.call(f"setting the start value of '{variable.name}'", setter,
                      [variable.valueReference], value if isinstance(value, list) else [value])

    def do_step(self, t, h):
        """doStep(t, h); None, or the time at which the FMU asks to end the simulation."""
        what = f"doStep(t = {t:.6g} s, h = {h:.6g} s)"
        if self.fmi == 3:
            _, terminate, early, last = self.call(what, self.fmu.doStep, t, h)
            return (last if early else t + h) if terminate else None
        from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated
        try:
            self.fmu.doStep(t, h)
            return None
        except Exception as exc:
            if getattr(exc, "status", None) != 2:                 # fmi2Discard
                self.call(what, _raise, exc)
        if self.call("getBooleanStatus", self.fmu.getBooleanStatus, fmi2Terminated):
            return self.call("getRealStatus", self.fmu.getRealStatus, fmi2LastSuccessfulTime)
        self.failed = "error"
        raise FMUError(f"{self.where}: {what} was discarded and the FMU did not ask to "
                       f"terminate (cosim does not repeat a step){self._last_message()}")

    def event_iteration(self, t=None):
        """Update the discrete states until they settle; returns the next time event or None."""
        update = self.fmu.newDiscreteStates if self.fmi == 2 else self.fmu.updateDiscreteStates
        self.states_changed = False
        for _ in range(1000):
            needed, terminate, _, changed, defined, next_time = self.call(
                "newDiscreteStates" if self.fmi == 2 else "updateDiscreteStates", update)
            self.states_changed |= bool(changed)
            if terminate and t is None:
                raise FMUError(f"{self.where}: the FMU asked to end the simulation in its "
                               f"initialization")
            if terminate:
                raise Terminate(f"{self.where}: the FMU ended the simulation at t = {t:.6g} s "
                                f"(event iteration)", self.block, t, t)
            if not needed:
                return float(next_time) if defined else None
        raise FMUError(f"{self.where}: the FMU's event iteration did not settle in 1000 rounds")

    def get_states(self, nx):
        x = np.empty(nx)
        if nx:
            self.call("getContinuousStates", self.fmu.getContinuousStates,
                      x.ctypes.data_as(_DOUBLES), nx)
        return x

    def close(self, after_error=False):
        """Terminate (if initialized and healthy), free the instance, unload the library.

        After a fatal status the FMI standard allows no further call, not even freeInstance
        (PythonFMU's crashes the interpreter then): the instance is left as it is."""
        fmu = self.fmu
        if self.failed == "fatal":
            return
        healthy = False
        try:
            if self.initialized and not (self.failed or after_error):
                self.call("terminate", fmu.terminate)
            healthy = not (self.failed or after_error)
        finally:
            try:
                if healthy:        # the library stays loaded for the block's next instance
                    (fmu.fmi2FreeInstance if self.fmi == 2 else fmu.fmi3FreeInstance)(fmu.component)
                    unload = weakref.finalize(self.block, fmu.freeLibrary)    # with the block
                    unload.atexit = False
                    self.block._loaded = (fmu, unload)
                else:
                    fmu.freeInstance()
            except Exception as exc:
                log.warning("%s: freeInstance failed (%s)", self.where, exc)


def _take_loaded(block):
    """The fmpy FMU whose library the block's last healthy instance left loaded (None: none),
    no longer the block's: unloading it is the taker's."""
    kept, block._loaded = getattr(block, "_loaded", None), None
    if kept is None:
        return None
    fmu, unload = kept
    unload.detach()
    return fmu


class _Values:
    """Get and set FMU variables (scalars and FMI 3 arrays, flat in order) as one float64
    vector; `chosen(variable)` limits them to a subset, keeping the positions."""

    def __init__(self, variables, fmi, chosen=None):
        groups, pos = {}, 0
        for v in variables:
            n = fmivars.size_of(v)
            if chosen is None or chosen(v):
                index, vrs = groups.setdefault(_accessor(v.type, fmi), ([], []))
                index.extend(range(pos, pos + n))
                vrs.append(v.valueReference)
            pos += n
        self.fmi = fmi
        self.index = np.array(sorted(i for index, _ in groups.values() for i in index), dtype=np.intp)
        self.size = len(self.index)
        self.groups = [(name, np.array(index, dtype=np.intp), vrs)
                       for name, (index, vrs) in groups.items()]

    def pick(self, values):
        """The subset's values out of the full vector."""
        return values[self.index].copy()

    def get(self, inst):
        out = np.empty(self.size)
        for name, index, vrs in self.groups:
            extra = (len(index),) if self.fmi == 3 else ()
            out[index] = inst.call(f"get{name}", getattr(inst.fmu, "get" + name), vrs, *extra)
        return out

    def set(self, inst, values):
        for name, index, vrs in self.groups:
            chosen = values[index]
            if name == "Boolean":
                chosen = [bool(v) for v in chosen]
            elif name not in ("Real", "Float64", "Float32"):
                chosen = [int(round(v)) for v in chosen]
            inst.call(f"set{name}", getattr(inst.fmu, "set" + name), vrs, list(chosen))

    def set_derivatives(self, inst, derivatives):
        """First time derivatives of the Real variables (FMI 2 setRealInputDerivatives)."""
        for name, index, vrs in self.groups:
            if name == "Real":
                inst.call("setRealInputDerivatives", inst.fmu.setRealInputDerivatives, vrs,
                          [1] * len(vrs), [float(v) for v in derivatives[index]])


def _flat(u):
    return np.concatenate(u) if len(u) > 1 else (np.asarray(u[0], dtype=float) if u
                                                 else np.zeros(0))


def _raise(exc):
    raise exc


def _accessor(fmi_type, fmi):
    """The fmpy get/set suffix for a variable type: 'Real', 'Integer', 'Float64', 'Int32', ..."""
    if fmi == 2:
        return "Integer" if fmi_type == "Enumeration" else fmi_type
    return "Int64" if fmi_type == "Enumeration" else fmi_type


_FMI2_TARGETS = weakref.WeakValueDictionary()     # componentEnvironment -> _Instance
_FMI2_LOGGER = []                                 # the one logger callback, never freed


def _fmi2_dispatch(env, instance_name, status, category, message):
    target = _FMI2_TARGETS.get(env or 0)
    if target is not None:
        target._record(status, category, message)


def _fmi2_callbacks(target):
    """FMI 2 callbacks whose logger reaches `target` (through point_fmi2_proxy's logger)."""
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions)
    key = id(target)
    _FMI2_TARGETS[key] = target
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = point_fmi2_proxy()
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    callbacks.componentEnvironment = key
    return callbacks


def point_fmi2_proxy():
    """Point fmpy's proxy that formats FMI 2's variadic log messages at cosim's one permanent
    logger, which dispatches on componentEnvironment; returns the proxy, the logger to give
    an FMU. The proxy keeps ONE target in a static variable for every instance, and
    fmpy.simulate_fmu points it at a callback of its own that is freed when it returns: a
    later message of any instance would call freed memory (a crash)."""
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy
    if not _FMI2_LOGGER:
        _FMI2_LOGGER.append(fmi2CallbackLoggerTYPE(_fmi2_dispatch))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _FMI2_LOGGER[0]
    addLoggerProxy(ctypes.byref(callbacks))     # the target kept, the field set to the proxy
    return callbacks.logger
