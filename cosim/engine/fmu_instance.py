"""One FMU instance through fmpy's low-level FMI 2.0 calls, with its log captured.

:class:`FmuInstance` extracts the FMU, instantiates it with a logger that keeps every
message (so a failing call can be reported with the FMU's own reason), and offers
:class:`RealGroup`: a fixed set of value references with preallocated ctypes arrays, so a
get or set in the stepping loop costs one FMI call and no Python list building.
"""
from __future__ import annotations

import ctypes
from functools import partial
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Real,
    fmi2ValueReference,
)

from . import compat, fmi_log
from ..messages import log, shows

STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]


class FmuCallError(RuntimeError):
    """An FMI call that returned a status worse than Warning; carries the FMU's log."""

    def __init__(self, instance: str, call: str, status: str, messages: list[str],
                 refused: bool = False):
        reason = messages[-1] if messages else "no message from the FMU"
        verdict = "refused" if refused else f"returned {status}"
        super().__init__(f"{instance}: {call} {verdict}: {reason}")
        #: the FMI status the call returned ("Error" for an error only logged under OK)
        self.status, self.messages = status, messages
        #: True when the call returned OK or Warning but the FMU logged an error: an FMU
        #: without our C layer (fmi_facade.native), whose pythonfmu binary returns OK
        self.from_log = refused


class RealGroup:
    """Value references of one kind of exchange, with reusable buffers."""

    def __init__(self, instance: "FmuInstance", names: list[str]):
        self.instance = instance
        self.names = list(names)
        self.n = len(names)
        self.vrs = (fmi2ValueReference * self.n)(*[instance.vr(n) for n in names])
        self.buffer = (fmi2Real * self.n)()
        self.array = np.ctypeslib.as_array(self.buffer)  # a view: no copy on get or set
        self._get = instance.fast("fmi2GetReal")
        self._set = instance.fast("fmi2SetReal")

    def get(self) -> np.ndarray:
        """Read into ``array`` (the same array every time) and return it."""
        self._get(self.vrs, self.n, self.buffer)
        return self.array

    def set(self, values=None) -> None:
        """Write ``values``, or what is already in ``array`` when None."""
        if values is not None:
            self.array[:] = values
        self._set(self.vrs, self.n, self.buffer)

    def bound(self, function: str):
        """The raw fmi2GetReal or fmi2SetReal of this group with every argument bound:
        a call takes none and returns the status, unchecked (the master's loop checks)."""
        return self.instance.bound(function, self.vrs, ctypes.c_size_t(self.n), self.buffer)


class FmuInstance:
    def __init__(self, path: str | Path, instance_name: str):
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: no such FMU (run 'cosim build')")
        self.name = instance_name
        self.description = read_model_description(str(self.path))
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.unzip_dir = compat.extract_fresh(self.path)
        self.messages: list[str] = []
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory, self._callbacks.freeMemory = compat.memory_callbacks()
        # Not fmpy.logging.addLoggerProxy: it keeps the logger in one static variable, so
        # with two instances every message reached the last one (seen here). Our FMUs pass
        # the message as a printf format with no arguments ("%" escaped as "%%").
        #: the FMI call log (:mod:`cosim.engine.fmi_log`) open when this instance was made
        self.call_log = fmi_log.sink()
        logger = None if self.call_log is None else \
            (lambda line, file=self.call_log: file.write(f"{instance_name}: {line}\n"))
        self.fmu = FMU2Slave(guid=self.description.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=self.description.coSimulation.modelIdentifier,
                             instanceName=instance_name, fmiCallLogger=logger)
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.alive = True
        self.stepping = False
        self._do_step = None

    def _log(self, env, instance, status, category, message):
        text = message.decode("utf-8", "replace").replace("%%", "%")
        self.messages.append(f"[{STATUS[status] if 0 <= status < 6 else status}] {text}")
        if self.call_log is not None:
            self.call_log.write(f"{self.name}: {self.messages[-1]}\n")

    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise KeyError(f"{self.path.name} has no variable {name!r}") from None

    def call(self, what: str, function, *args):
        """Call an fmi2 function; raise :class:`FmuCallError` on Discard, Error or Fatal."""
        before = len(self.messages)
        try:
            function(*args)
        except FMICallException as exc:
            status = STATUS[exc.status] if 0 <= exc.status < 6 else str(exc.status)
            raise FmuCallError(self.name, what, status, self.messages[before:]) from None
        # An FMU built without our C layer answers a refused call with fmi2OK and an error
        # in the log (see fmi_facade.slave): a call that logged an error has failed.
        self._check(what, 0, before)

    def fast(self, function: str):
        """The raw ctypes fmi2 function bound to this instance, with the checks of
        :meth:`call` but without fmpy's per-call wrapper: for the stepping loop."""
        f = self._logged(function, compat.raw_function(self.fmu, function))
        component, messages = self.fmu.component, self.messages

        def call(*args):
            before = len(messages)
            status = f(component, *args)
            if status > 1 or len(messages) != before:
                self._check(function, status, before)
        return call

    def bound(self, function: str, *args):
        """The raw ctypes fmi2 function with this instance's component and ``args``
        bound: the unchecked call the master's loop makes (:class:`cosim.engine.master._Stepper`).
        With every argument a ctypes object already (the groups' arrays, a size_t), the
        call goes through a prototype without argtypes: ctypes then converts nothing,
        0.39 against 0.83 us a call here. Otherwise (fmi2DoStep's time and step, Python
        floats) through fmpy's, which converts them."""
        raw = compat.raw_function(self.fmu, function)
        component = ctypes.c_void_p(self.fmu.component)
        if self.call_log is not None:
            return partial(self._logged(function, raw), component, *args)
        if args and all(isinstance(a, ctypes._SimpleCData | ctypes.Array) for a in args):
            unconverted = ctypes.cast(raw, ctypes.CFUNCTYPE(ctypes.c_int))
            return partial(unconverted, component, *args)
        return partial(raw, component, *args)

    def _logged(self, function: str, raw):
        """``raw``, logging each call in fmpy's format when a call log is open."""
        if self.call_log is None:
            return raw

        def call(*args):
            status = raw(*args)
            # fmpy's formatter wants plain numbers where it passes them
            shown = [a.value if isinstance(a, ctypes.c_void_p | ctypes.c_size_t) else a
                     for a in args]
            self.fmu._log_fmi_args(function, raw.argnames, raw.argtypes, shown, raw.restype,
                                   status)
            return status
        return call

    def _check(self, what: str, status: int, before: int) -> None:
        errors = [m for m in self.messages[before:] if m.startswith(("[Error]", "[Fatal]"))]
        if status > 1 or errors:
            # an error logged under fmi2OK: the refusal of an FMU without our layer
            name = "Error" if status <= 1 else STATUS[status] if status < 6 else str(status)
            raise FmuCallError(self.name, what, name, errors or self.messages[before:],
                               refused=status <= 1)

    # convenience wrappers used by tests and set-up code (not in the stepping loop)
    def set(self, names_values: dict[str, float]) -> None:
        for name, value in names_values.items():
            v = self.variables[name] if name in self.variables else None
            if v is None:
                raise KeyError(f"{self.path.name} has no variable {name!r}")
            if v.type == "Integer":
                self.call("fmi2SetInteger", self.fmu.setInteger, [v.valueReference], [int(value)])
            else:
                self.call("fmi2SetReal", self.fmu.setReal, [v.valueReference], [float(value)])

    def get(self, names: list[str]) -> np.ndarray:
        vrs = [self.vr(n) for n in names]
        out = []
        self.call("fmi2GetReal", lambda: out.extend(self.fmu.getReal(vrs)))
        return np.array(out)

    def group(self, names: list[str]) -> RealGroup:
        return RealGroup(self, names)

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self.call("fmi2SetupExperiment", self.fmu.setupExperiment, None, start_time, stop_time)

    def enter_initialization(self) -> None:
        self.call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)

    def exit_initialization(self) -> None:
        self.call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode)
        self.stepping = True

    def step(self, t: float, h: float) -> None:
        if self._do_step is None:
            self._do_step = self.fast("fmi2DoStep")
        self._do_step(t, h, 1)  # noSetFMUStatePriorToCurrentPoint = fmi2True

    def get_state_bytes(self) -> bytes:
        out = []

        def _get():
            state = self.fmu.getFMUstate()
            out.append(bytes(self.fmu.serializeFMUstate(state)))
            self.fmu.freeFMUstate(state)
        self.call("fmi2SerializeFMUstate", _get)
        return out[0]

    def set_state_bytes(self, blob: bytes) -> None:
        def _set():
            state = self.fmu.deSerializeFMUstate(blob)
            self.fmu.setFMUstate(state)
            self.fmu.freeFMUstate(state)
        self.call("fmi2DeSerializeFMUstate", _set)

    def reset(self) -> None:
        self.call("fmi2Reset", self.fmu.reset)
        self.stepping = False

    def close(self) -> None:
        """Terminate (if possible) and free; safe to call twice and after errors."""
        if not self.alive:
            return
        self.alive = False
        if self.stepping:  # FMI 2.0 allows fmi2Terminate only after initialization
            try:
                self.fmu.terminate()
            except Exception:
                pass
        self.fmu.freeInstance()
        compat.forget_resources(self.unzip_dir)
        if shows("debug"):  # what the FMU said
            for message in self.messages:
                log.debug(f"{self.name}: {message}")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
