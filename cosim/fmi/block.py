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

import numpy as np

from cosim.block import Block, Continuous, Discrete, Param, port_slices
from cosim.errors import Terminate

from . import costep, description, kernel as fmikernel, variables as fmivars
from .errors import FMUError
from .instance import DOUBLES, STATUS, Instance, Values, flat_inputs, take_loaded
from .structure import initial_feedthrough
from .unpack import check_binary, unpack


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
        "tolerance": Param(0.0, doc="relative tolerance a Co-Simulation FMU integrates with, "
                           "given to setupExperiment (0: the run's rtol, or the FMU's default "
                           "experiment's where that is tighter)", min=0.0),
    }
    cs_tolerance = None     # what a Co-Simulation FMU is given (see experiment)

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
        self._inputs = Values(in_vars, self.fmi)
        if self.kind == "me":     # set in continuous-time mode / only in event mode
            self._cont_in = Values(in_vars, self.fmi, lambda v: not fmivars.is_discrete(v))
            self._disc_in = Values(in_vars, self.fmi, fmivars.is_discrete)
        self._output_values()
        for port, values in zip(self.inputs, fmivars.input_starts(self.input_specs,
                                                                  self.start_values, self.fmi)):
            port.start = values
        self._archive = self._unzipdir = None
        kept = take_loaded(self)                                 # a new setup: a new load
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
        self._outputs = Values([v for s in self.output_specs for v in s.variables], self.fmi)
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
        raise FMUError(f"{self.where}: {call} failed with status {STATUS[status]}"
                       f"{inst._last_message()}")

    def _drop_unzipped(self):
        """Remove the unpacked folder (a failed load leaves none behind)."""
        archive, self._archive, self._unzipdir = self._archive, None, None
        if archive is not None:
            archive.cleanup()

    def _start_instance(self, t0, leave=True):
        """Instantiate, set the start values, enter the initialization (leave it too)."""
        try:
            inst = Instance(self, self._unzipped())
        except BaseException:
            if self._instance is None:
                self._drop_unzipped()
            raise
        try:
            if self._compiled is not None:
                self._compiled.bind(inst.fmu)
            if self._cs is not None:
                self._cs.bind(inst.fmu)
            inst.initialize(t0, self.start_values, self.cs_tolerance)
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
        relative_tolerance: parameter tolerance where set, else the run's rtol, or its
        DefaultExperiment's tolerance where that is tighter (the run's default rtol does not
        loosen the FMU's own)."""
        default = self.md.defaultExperiment
        own = float(default.tolerance) if default is not None and default.tolerance else rtol
        chosen = self.tolerance or min(rtol, own)
        self.cs_tolerance = chosen if self.kind == "cs" else None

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
            self._leave_initialization(self._running(), flat_inputs(u))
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
        flat = flat_inputs(u)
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
                      x.ctypes.data_as(DOUBLES), self.nx)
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
            self._inputs.set(inst, flat_inputs(u))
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
        inst.call("getDerivatives", get, dx.ctypes.data_as(DOUBLES), self.nx)
        return dx

    def zero_crossings(self, t, x, d, u):
        z = np.empty(self.n_zero_crossings)
        if self._fast and not self._initializing:        # the compiled kernels' run
            flat = flat_inputs(u)
            self._compiled.event_indicators(t, x, flat, z[:self.nz])
            self._update_pending(flat)
        else:
            inst = self._set(t, x, u)
            if self.nz:
                inst.call("getEventIndicators", inst.fmu.getEventIndicators,
                          z.ctypes.data_as(DOUBLES), self.nz)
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
        flat = flat_inputs(u)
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
        flat = flat_inputs(u)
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
        """The compiled loop over a run's intervals (RK45, ROS34PW2 or Rodas3 over the fused
        program) and the hits of its compiled Co-Simulation FMUs (cosim.fmi.segments), or None."""
        from . import segments
        return segments.segment_loop(run, method)

    @classmethod
    def takes_segments(cls, run):
        """True where the run's plan can run in that loop (the Rosenbrock methods' condition), else None."""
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
        if self._cs is not None and (du is None or self.fmi == 2):
            self._cs.run_step(inst, t, h, np.ascontiguousarray(u, dtype=float), master=True,
                              du=None if du is None else np.ascontiguousarray(du, dtype=float))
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
