"""One instantiated FMU of an FMU block (cosim.fmi.block), through fmpy: loading its binary
(or taking the one the block kept loaded), FMI 2 and 3 differences, the FMU's log messages
captured (FMI 2 through one permanent logger behind fmpy's proxy), failed calls raised as
FMUError quoting the FMU's last messages; and Values, the get/set of FMU variables as one
float64 vector."""
import ctypes
import logging
import weakref
from collections import deque

import fmpy
import numpy as np
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave

from cosim.errors import Terminate

from . import variables as fmivars
from .errors import FMUError

log = logging.getLogger("cosim")

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
DOUBLES = ctypes.POINTER(ctypes.c_double)


class Instance:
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
        loaded = take_loaded(block)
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
            label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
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
            label = f" with status {STATUS[status]}" if isinstance(status, int) \
                and 0 <= status < len(STATUS) else ""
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
                      x.ctypes.data_as(DOUBLES), nx)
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


def take_loaded(block):
    """The fmpy FMU whose library the block's last healthy instance left loaded (None: none),
    no longer the block's: unloading it is the taker's."""
    kept, block._loaded = getattr(block, "_loaded", None), None
    if kept is None:
        return None
    fmu, unload = kept
    unload.detach()
    return fmu


class Values:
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


def flat_inputs(u):
    """The input ports' values (a list of arrays) as one float vector."""
    return np.concatenate(u) if len(u) > 1 else (np.asarray(u[0], dtype=float) if u
                                                 else np.zeros(0))


def _raise(exc):
    raise exc


def _accessor(fmi_type, fmi):
    """The fmpy get/set suffix for a variable type: 'Real', 'Integer', 'Float64', 'Int32', ..."""
    if fmi == 2:
        return "Integer" if fmi_type == "Enumeration" else fmi_type
    return "Int64" if fmi_type == "Enumeration" else fmi_type


_FMI2_TARGETS = weakref.WeakValueDictionary()     # componentEnvironment -> Instance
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
