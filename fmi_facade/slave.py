"""Shared FMI plumbing for the pythonfmu slaves: values by reference, calling-sequence
checks, errors that never crash the host, and pickle-free state.

How errors reach the host. The FMU's binary is our C layer (fmi_facade/native) in front
of pythonfmu 0.7's; the slave records the outcome of each call in a struct the layer
shares with it (:mod:`fmi_facade.outcome`), and the layer returns that status and logs
the reason, whatever loggingOn says:
  * **fmi2Discard** only for a step that another input or a shorter step can cure: a
    non-finite input, a step that would need more than the allowed sub-steps. The state
    is left untouched and fmi2Terminated stays false. (fmpy and fmusim retry such a step
    for as long as it is discarded, so nothing else may be.)
  * **fmi2Error** for every other refusal: invalid parameters at
    fmi2ExitInitializationMode (the instance then enters the ``error`` state, left by
    fmi2Reset), among them any parameter outside the [min, max] its table declares, a
    call in a state where FMI 2.0 forbids it, an unknown value reference, a set of an
    output, a step size that is not positive and finite, a communication point that is
    not finite or not the FMU's time, a state blob that is not ours; and a step whose
    result would not be finite although its inputs are finite and its parameters valid
    (:class:`StepFailed`: no retry can cure it). The call changes nothing.
  * No Python exception ever reaches pythonfmu: its exception path (fmi2Fatal) releases
    objects it still uses, which corrupted the host's heap in our tests (a segfault in the
    garbage collector of a pytest host, seen here).
The layer also serves the stepping loop's fmi2GetReal and fmi2SetReal of inputs from
``self.values`` (shared through the same struct, see :func:`fmi_facade.outcome.share`),
so that array is written in place and never replaced, and inputs are read from it in
:meth:`TableSlave.advance`, never cached elsewhere.
Without the layer (a slave created in Python) the reason goes to pythonfmu's log with
status fmi2Error and the call returns fmi2OK. Log text is escaped for printf (``%`` ->
``%%``), since the wrapper uses it as a format string.
"""
from __future__ import annotations

import ctypes
import math
from abc import abstractmethod

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from . import outcome as _outcome
from . import state_blob
from .variables import VariableTable

PHASES = ("instantiated", "initialization", "step", "terminated", "error")


class _Refused(Exception):
    """A refused call; caught at the FMI entry point, never seen by pythonfmu."""


class StepFailed(str):
    """The reason :meth:`TableSlave.advance` gives for a step that no retry can cure (a
    non-finite result from finite inputs and valid parameters): fmi2Error, where a plain
    message is fmi2Discard."""


def _escape(text: str) -> str:
    return str(text).replace("%", "%%")


def _entry(refused_value):
    """Wrap an FMI entry point: a refusal, or any bug, returns ``refused_value(*args)``
    after logging, instead of raising into the wrapper."""
    def wrap(method):
        def entry(self, *args):
            try:
                return method(self, *args)
            except _Refused:
                pass
            except Exception as exc:  # a bug must not take the host down
                self._report(_outcome.ERROR, f"internal error in {method.__name__}: "
                                             f"{type(exc).__name__}: {exc}")
            return refused_value(*args)
        entry.__name__ = method.__name__
        entry.__doc__ = method.__doc__
        return entry
    return wrap


def _none(*args):
    return None


def _nan_per_vr(vrs, *args):
    # The wrapper reads exactly len(vrs) values back: always return that many.
    return [float("nan")] * len(vrs)


def _false(*args):
    return False


def _nan_int(vrs, *args):
    return [0] * len(vrs)


def _false_per_vr(vrs, *args):
    return [False] * len(vrs)


def _empty_per_vr(vrs, *args):
    return [""] * len(vrs)


def all_finite(x: np.ndarray) -> bool:
    """Whether every entry is finite: x * 0 is 0 where x is finite and NaN elsewhere, and
    its sum cannot overflow. Two ufunc calls, where np.isfinite(x).all() is three with
    a Python-level method, which counts in a per-step check."""
    return math.isfinite(np.add.reduce(x * 0.0))


def hold_reference(obj) -> None:
    """One more reference to ``obj`` that nothing ever releases (see build.py).

    Not a list of them: each entry of a list is released when the list goes (at the
    latest in Py_Finalize), and pythonfmu has already released those references, so a
    Python host's exit freed the FMU script's globals and then wrote into the freed dict
    (found with valgrind: list_dealloc reading a dict it had just freed)."""
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


class TableSlave(Fmi2Slave):
    """Base of both FMUs. Subclasses set ``TABLE``, ``DIGEST`` and implement the hooks
    :meth:`build`, :meth:`initial_outputs`, :meth:`advance`, :meth:`model_arrays` and
    :meth:`restore_arrays`. All values live in ``self.values`` indexed by value reference.
    """

    TABLE: VariableTable
    DIGEST: str = ""
    START_TOLERANCE = 1e-9  # relative mismatch allowed between t and the FMU's time

    def __init__(self, **kwargs):
        self._outcome = _outcome.claim()
        super().__init__(**kwargs)
        # replaced never, written in place only: the layer may hold its address
        self.values = np.array(self.TABLE.start_values(), dtype=float)
        self._types = [v.type for v in self.TABLE.rows]
        if self._outcome is not None:
            self._serve = np.array([
                (_outcome.SERVE_GET if v.type == "Real" else 0)
                | (_outcome.SERVE_SET if v.type == "Real" and v.causality == "input" else 0)
                for v in self.TABLE.rows], dtype=np.uint8)
            _outcome.share(self._outcome, self.values, self._serve)
        # The stepping loop sets and gets the same few lists of references every step:
        # they are validated once per (kind, references, phase) and cached as an index.
        self._checked: dict[tuple, np.ndarray] = {}
        #: the step in C the layer runs (:meth:`offer_kernel`); then its buffers, not the
        #: model's own, hold the state
        self.kernel = None
        self.phase = "instantiated"
        self._time = 0.0
        self.time = 0.0
        self.error = ""

    # ----- hooks --------------------------------------------------------------------------
    @abstractmethod
    def build(self) -> None:
        """Validate the parameters in ``self.values`` and build the model; raise
        ``ValueError`` naming the parameter if one is invalid."""

    @abstractmethod
    def initial_outputs(self) -> None:
        """Write the outputs at the start time into ``self.values`` (initialization mode)."""

    def initialized(self) -> None:
        """Called when fmi2ExitInitializationMode has succeeded (the step phase begins)."""

    @abstractmethod
    def advance(self, t: float, h: float) -> str | None:
        """Advance from ``t`` by ``h``; return None on success or a message on refusal
        (the state must then be unchanged): a :class:`StepFailed` where no retry can
        cure it, a plain message where another input or a shorter step can. Write the
        outputs into ``self.values``.
        Silence numpy's floating-point warnings where they can arise (np.errstate, once:
        it costs 3 us): the result is checked for finiteness, and a warning would only
        print to the host's stderr."""

    @abstractmethod
    def model_arrays(self) -> dict[str, np.ndarray]:
        """Every piece of internal state as arrays (copies)."""

    @abstractmethod
    def restore_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Inverse of :meth:`model_arrays`, after :meth:`build` for the same parameters."""

    @property
    def phase(self) -> str:
        return self._phase

    @phase.setter
    def phase(self, value: str) -> None:
        self._phase = value
        if self._outcome is not None:  # the layer checks fmi2SetupExperiment with it
            self._outcome.phase = PHASES.index(value)

    @property
    def time(self) -> float:
        """The FMU's time [s]; with the layer, in the struct it shares, since the layer's
        fmi2DoStep advances it when it runs the kernel itself."""
        return self._outcome.time if self._outcome is not None else self._time

    @time.setter
    def time(self, value: float) -> None:
        if self._outcome is not None:
            self._outcome.time = value
        self._time = value

    # ----- the step in C (fmi_facade/native/kernels.h) ------------------------------------
    def kernel_step(self, name: str):
        """The layer's kernel ``name`` ("plant_step", "controller_step") as a ctypes
        function, or None without the layer: the slave then steps with numpy."""
        from . import kernels
        return kernels.step_function(getattr(self._outcome, name)) if self._outcome else None

    def references(self, index) -> np.ndarray:
        """The value references an index into ``self.values`` selects (a slice or an
        index array, as :meth:`VariableTable.index_of` gives), as an array: what a
        kernel's struct points at."""
        return np.arange(len(self.values))[index]

    def offer_kernel(self, kind: int, kernel) -> None:
        """Let the layer's fmi2DoStep run ``kernel`` (a PlantKernel or ControllerKernel;
        None: no kernel) without Python. Called after every rebuild: the struct it points
        at is republished, with a new generation, before the old one may go."""
        if self._outcome is not None:
            self._outcome.kernel = kind if kernel is not None else 0
            self._outcome.context = kernel.pointer if kernel is not None else None
            self._outcome.generation += 1
        self.kernel = kernel

    # ----- errors -------------------------------------------------------------------------
    def _report(self, status: int, message: str) -> None:
        """The reason of a refusal: to the layer, which returns ``status`` and logs it, or
        (no layer) to pythonfmu's log."""
        if self._outcome is not None:
            _outcome.record(self._outcome, status, message)
        else:
            self.log(_escape(message), Fmi2Status.error)

    def _fail(self, message: str):
        self._report(_outcome.ERROR, message)
        raise _Refused(message)

    def _require_phase(self, call: str, *allowed: str) -> None:
        if self.phase not in allowed:
            self._fail(f"{call} is not allowed in the {self.phase} state "
                       f"(FMI 2.0 allows it in: {', '.join(allowed)})")

    def _check_vrs(self, vrs, kind: str) -> np.ndarray:
        key = (kind, tuple(vrs))
        index = self._checked.get(key)
        if index is None:
            for vr in key[1]:
                if not (isinstance(vr, int) and 0 <= vr < len(self._types)
                        and self._types[vr] == kind):
                    # fmi2ValueReference is unsigned; pythonfmu hands over a signed int
                    self._fail(f"fmi2Get/Set{kind}: no {kind} variable has value reference "
                               f"{vr % 2**32}")
            index = self._remember(key, np.array(key[1], dtype=np.intp))
        return index

    def _remember(self, key: tuple, index: np.ndarray) -> np.ndarray:
        if len(self._checked) > 256:  # a host that never repeats a list: keep memory flat
            self._checked.clear()
        self._checked[key] = index
        return index

    def _settable(self, vr: int) -> bool:
        v = self.TABLE.rows[vr]
        if v.causality == "input":
            return self.phase in ("instantiated", "initialization", "step")
        if v.causality == "parameter":
            return self.phase in ("instantiated", "initialization") or (
                v.variability == "tunable" and self.phase == "step")
        return False

    # ----- life cycle -------------------------------------------------------------------
    @_entry(_none)
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._require_phase("fmi2SetupExperiment", "instantiated")
        if not np.isfinite(start_time):
            self._fail(f"fmi2SetupExperiment: start time {start_time} is not finite")
        self.time = float(start_time)

    @_entry(_none)
    def enter_initialization_mode(self):
        self._require_phase("fmi2EnterInitializationMode", "instantiated")
        self.phase = "initialization"

    @_entry(_none)
    def exit_initialization_mode(self):
        self._require_phase("fmi2ExitInitializationMode", "initialization")
        self._build_or_fail(enter_error=True)
        self.initial_outputs()
        self.phase = "step"
        self.initialized()

    def _build_or_fail(self, enter_error: bool = False):
        # a value outside its declared range is refused as such: the model never sees it
        problem = self.TABLE.outside_range(self.values)
        if problem is None:
            try:
                with np.errstate(all="ignore"):  # extreme parameters are refused, not warned
                    self.build()
            except ValueError as exc:
                problem = str(exc)
        if problem is not None:
            self.error = f"invalid parameters: {problem}"
            if enter_error:
                self.phase = "error"
            self._fail(self.error)

    @_entry(_false)
    def do_step(self, current_time, step_size):
        if self._phase != "step":
            reason = f": {self.error}" if self.phase == "error" else ""
            self._fail(f"fmi2DoStep is not allowed in the {self.phase} state{reason}")
        if not (math.isfinite(step_size) and step_size > 0):
            self._fail(f"fmi2DoStep: communication step size {step_size} must be positive "
                       f"and finite; the state is unchanged")
        # NaN passes the comparison below, and then becomes the FMU's time
        if not math.isfinite(current_time):
            self._fail(f"fmi2DoStep: communication point t = {current_time} s is not "
                       f"finite; the FMU is at t = {self.time} s; the state is unchanged")
        if abs(current_time - self.time) > self.START_TOLERANCE * max(1.0, abs(self.time)):
            self._fail(f"fmi2DoStep: step starts at t = {current_time} s but the FMU is at "
                       f"t = {self.time} s; the state is unchanged")
        end = float(current_time) + float(step_size)
        if not math.isfinite(end):
            self._fail(f"fmi2DoStep: a step of {step_size} s from t = {current_time} s ends "
                       f"at a time that is not finite; the state is unchanged")
        problem = self.advance(float(current_time), float(step_size))
        if problem:
            return self._refuse(problem)
        self.time = end
        return True

    def _refuse(self, message: str) -> bool:
        """fmi2Discard where the step may be retried (other inputs, a shorter step);
        fmi2Error for a :class:`StepFailed`."""
        status = _outcome.ERROR if isinstance(message, StepFailed) else _outcome.DISCARD
        self._report(status, message + "; the state is unchanged")
        return False

    @_entry(_none)
    def terminate(self):
        self._require_phase("fmi2Terminate", "step")  # stepComplete or stepFailed
        self.phase = "terminated"

    # ----- values -------------------------------------------------------------------------
    def _get(self, vrs, kind: str):
        if self.phase == "instantiated":
            self._fail(f"fmi2Get{kind} is not allowed before fmi2EnterInitializationMode")
        vrs = self._check_vrs(vrs, kind)
        if self.phase == "initialization":
            self._build_or_fail()
            self.initial_outputs()
        return self.values[vrs]

    def _set(self, vrs, values, kind: str):
        key = ("set", self.phase, kind, tuple(vrs))
        index = self._checked.get(key)
        if index is None:
            index = self._check_vrs(vrs, kind)
            for vr in index.tolist():
                if not self._settable(vr):
                    v = self.TABLE.rows[vr]
                    self._fail(f"fmi2Set{kind}: variable {v.name} ({v.causality}, "
                               f"{v.variability}) cannot be set in the {self.phase} state")
            self._remember(key, index)
        self.values[index] = values

    @_entry(_nan_per_vr)
    def get_real(self, vrs):
        return self._get(vrs, "Real").tolist()

    @_entry(_nan_int)
    def get_integer(self, vrs):
        return [int(v) for v in self._get(vrs, "Integer")]

    @_entry(_none)
    def set_real(self, vrs, values):
        self._set(vrs, values, "Real")

    @_entry(_none)
    def set_integer(self, vrs, values):
        self._set(vrs, values, "Integer")

    # Neither FMU has Boolean or String variables: any reference to one is refused.
    @_entry(_false_per_vr)
    def get_boolean(self, vrs):
        return self._check_vrs(vrs, "Boolean")

    @_entry(_none)
    def set_boolean(self, vrs, values):
        self._check_vrs(vrs, "Boolean")

    @_entry(_empty_per_vr)
    def get_string(self, vrs):
        return self._check_vrs(vrs, "String")

    @_entry(_none)
    def set_string(self, vrs, values):
        self._check_vrs(vrs, "String")

    # ----- state --------------------------------------------------------------------------
    @_entry(_none)
    def _get_fmu_state(self):
        arrays = {"__values": self.values.copy(), "__time": np.array(self.time),
                  "__phase": np.array(PHASES.index(self.phase))}
        if self.phase in ("step", "terminated"):
            arrays.update(self.model_arrays())
        return arrays

    @_entry(_none)
    def _set_fmu_state(self, state):
        if isinstance(state, dict) and "__refused" in state:
            self._fail(f"fmi2DeSerializeFMUstate: {state['__refused']}")
        if not isinstance(state, dict) or "__values" not in state \
                or state["__values"].shape != self.values.shape:
            self._fail("fmi2SetFMUstate: the state does not belong to this FMU")
        phase = int(state["__phase"])
        if not 0 <= phase < len(PHASES):
            self._fail("fmi2SetFMUstate: the state has an unknown phase")
        self.values[:] = state["__values"]
        self.time = float(state["__time"])
        self.phase = PHASES[phase]
        if self.phase in ("step", "terminated"):
            self._build_or_fail()
            try:
                self.restore_arrays(state)
            except (KeyError, ValueError) as exc:
                self._fail(f"fmi2SetFMUstate: the state does not fit this FMU ({exc})")

    @classmethod
    def _fmu_state_to_bytes(cls, state) -> bytes:
        try:
            return state_blob.encode(cls.__name__, cls.DIGEST, state)
        except Exception:  # not a state of ours: an empty blob, refused on the way back
            return b""

    @classmethod
    def _fmu_state_from_bytes(cls, blob: bytes):
        try:
            return state_blob.decode(blob, cls.__name__, cls.DIGEST)
        except Exception as exc:
            # No instance to log with here: fmi2SetFMUstate reports the refusal.
            return {"__refused": str(exc)}
