"""Shared FMI plumbing for the pythonfmu slaves: values by reference, calling-sequence
checks, errors that never crash the host, and pickle-free state.

How errors reach the host (pythonfmu 0.7 C++ wrapper):
  * ``do_step`` returning ``False`` gives **fmi2Discard**. Bad inputs (NaN, Inf), a
    non-positive or non-finite step, a step that does not start at the current time and a
    step whose result would not be finite all take this path: a log message names the
    cause and the state is left untouched, so the master may retry with other inputs.
  * A Python exception gives **fmi2Fatal** with the message logged. This is used where
    FMI offers no softer path through pythonfmu: invalid parameters at
    ``fmi2ExitInitializationMode``, a call in a state where FMI 2.0 forbids it, an unknown
    value reference, and a state blob that is refused.
    The wrapper drops one reference to the instance, its class and its log queue on every
    exception and drops them again in ``fmi2FreeInstance``; :func:`_pin` keeps one extra
    reference to each so that the double release cannot free live memory and crash the
    host. The cost is a few kB kept per fatal error.
  * Log text is escaped for printf (``%`` -> ``%%``), since the wrapper uses it as a
    format string.
"""
from __future__ import annotations

import weakref
from abc import abstractmethod
from typing import Any

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from . import state_blob
from .variables import VariableTable

PHASES = ("instantiated", "initialization", "step", "terminated")
_LIVE: "weakref.WeakSet[TableSlave]" = weakref.WeakSet()
_PINNED: list[Any] = []


class FmuError(Exception):
    """Raised deliberately to make pythonfmu return fmi2Fatal with this message."""


def _escape(text: str) -> str:
    return str(text).replace("%", "%%")


def _pin(*objects) -> None:
    _PINNED.extend(objects)


class TableSlave(Fmi2Slave):
    """Base of both FMUs. Subclasses set ``TABLE``, ``DIGEST`` and implement the hooks
    :meth:`build`, :meth:`initial_outputs`, :meth:`advance`, :meth:`model_arrays` and
    :meth:`restore_arrays`. All values live in ``self.values`` indexed by value reference.
    """

    TABLE: VariableTable
    DIGEST: str = ""
    START_TOLERANCE = 1e-9  # relative mismatch allowed between t and the FMU's time

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        _LIVE.add(self)
        self.values = np.array(self.TABLE.start_values(), dtype=float)
        self._types = [v.type for v in self.TABLE.rows]
        self._causality = [v.causality for v in self.TABLE.rows]
        self._variability = [v.variability for v in self.TABLE.rows]
        self.phase = "instantiated"
        self.time = 0.0

    # ----- hooks --------------------------------------------------------------------------
    @abstractmethod
    def build(self) -> None:
        """Validate the parameters in ``self.values`` and build the model; raise
        ``ValueError`` naming the parameter if one is invalid."""

    @abstractmethod
    def initial_outputs(self) -> None:
        """Write the outputs at the start time into ``self.values`` (initialization mode)."""

    @abstractmethod
    def advance(self, t: float, h: float) -> str | None:
        """Advance from ``t`` by ``h``; return None on success or a message on refusal
        (the state must then be unchanged). Write the outputs into ``self.values``."""

    @abstractmethod
    def model_arrays(self) -> dict[str, np.ndarray]:
        """Every piece of internal state as arrays (copies)."""

    @abstractmethod
    def restore_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Inverse of :meth:`model_arrays`, after :meth:`build` for the same parameters."""

    # ----- errors -------------------------------------------------------------------------
    def _fail(self, message: str):
        self.log(_escape(message), Fmi2Status.fatal)
        _pin(self, type(self), self.log_queue)
        raise FmuError(_escape(message))

    def _require_phase(self, call: str, *allowed: str) -> None:
        if self.phase not in allowed:
            self._fail(f"{call} is not allowed in the {self.phase} state "
                       f"(FMI 2.0 allows it in: {', '.join(allowed)})")

    def _check_vrs(self, vrs, kind: str) -> list[int]:
        vrs = [int(v) for v in vrs]
        for vr in vrs:
            if not 0 <= vr < len(self._types) or self._types[vr] != kind:
                self._fail(f"fmi2Get/Set{kind}: no {kind} variable has value reference {vr}")
        return vrs

    # ----- life cycle -------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._require_phase("fmi2SetupExperiment", "instantiated")
        if not np.isfinite(start_time):
            self._fail(f"fmi2SetupExperiment: start time {start_time} is not finite")
        self.time = float(start_time)

    def enter_initialization_mode(self):
        self._require_phase("fmi2EnterInitializationMode", "instantiated")
        self.phase = "initialization"

    def exit_initialization_mode(self):
        self._require_phase("fmi2ExitInitializationMode", "initialization")
        self._build_or_fail()
        self.initial_outputs()
        self.phase = "step"

    def _build_or_fail(self):
        try:
            self.build()
        except ValueError as exc:
            self._fail(f"invalid parameters: {exc}")

    def do_step(self, current_time, step_size):
        if self.phase != "step":
            self.log(_escape(f"fmi2DoStep is not allowed in the {self.phase} state"),
                     Fmi2Status.error)
            return False
        if not (np.isfinite(step_size) and step_size > 0):
            return self._refuse(f"fmi2DoStep: communication step size {step_size} must be "
                                f"positive and finite")
        if abs(current_time - self.time) > self.START_TOLERANCE * max(1.0, abs(self.time)):
            return self._refuse(f"fmi2DoStep: step starts at t = {current_time} s but the "
                                f"FMU is at t = {self.time} s")
        try:
            problem = self.advance(float(current_time), float(step_size))
        except Exception as exc:  # a bug must not take the host down
            problem = f"internal error in doStep: {type(exc).__name__}: {exc}"
        if problem:
            return self._refuse(problem)
        self.time = float(current_time) + float(step_size)
        return True

    def _refuse(self, message: str) -> bool:
        self.log(_escape(message + "; the state is unchanged"), Fmi2Status.error)
        return False

    def terminate(self):
        self._require_phase("fmi2Terminate", "step", "initialization")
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
        vrs = self._check_vrs(vrs, kind)
        for vr in vrs:
            causality, variability = self._causality[vr], self._variability[vr]
            name = self.TABLE.rows[vr].name
            if causality == "input":
                ok = self.phase != "terminated"
            elif causality == "parameter":
                ok = self.phase in ("instantiated", "initialization") or (
                    variability == "tunable" and self.phase == "step")
            else:
                ok = False
            if not ok:
                self._fail(f"fmi2Set{kind}: variable {name} ({causality}, {variability}) "
                           f"cannot be set in the {self.phase} state")
        self.values[vrs] = values

    def get_real(self, vrs):
        return self._get(vrs, "Real").tolist()

    def get_integer(self, vrs):
        return [int(v) for v in self._get(vrs, "Integer")]

    def set_real(self, vrs, values):
        self._set(vrs, values, "Real")

    def set_integer(self, vrs, values):
        self._set(vrs, values, "Integer")

    # Neither FMU has Boolean or String variables: any reference to one is refused.
    def get_boolean(self, vrs):
        return self._check_vrs(vrs, "Boolean")

    def set_boolean(self, vrs, values):
        self._check_vrs(vrs, "Boolean")

    def get_string(self, vrs):
        return self._check_vrs(vrs, "String")

    def set_string(self, vrs, values):
        self._check_vrs(vrs, "String")

    # ----- state --------------------------------------------------------------------------
    def _get_fmu_state(self):
        arrays = {"__values": self.values.copy(), "__time": np.array(self.time),
                  "__phase": np.array(PHASES.index(self.phase))}
        if self.phase in ("step", "terminated"):
            arrays.update(self.model_arrays())
        return arrays

    def _set_fmu_state(self, state):
        if not isinstance(state, dict) or "__values" not in state \
                or state["__values"].shape != self.values.shape:
            self._fail("fmi2SetFMUstate: the state does not belong to this FMU")
        phase = int(state["__phase"])
        if not 0 <= phase < len(PHASES):
            self._fail("fmi2SetFMUstate: the state has an unknown phase")
        self.values = state["__values"].copy()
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
        return state_blob.encode(cls.__name__, cls.DIGEST, state)

    @classmethod
    def _fmu_state_from_bytes(cls, blob: bytes):
        try:
            return state_blob.decode(blob, cls.__name__, cls.DIGEST)
        except state_blob.StateBlobError as exc:
            # The wrapper releases the calling instance here but does not say which: keep
            # every live one (see the module docstring).
            _pin(cls, *list(_LIVE), *[s.log_queue for s in list(_LIVE)])
            raise FmuError(_escape(f"fmi2DeSerializeFMUstate: {exc}")) from None
