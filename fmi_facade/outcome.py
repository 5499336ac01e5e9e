"""The outcome of each FMI call, shared with the FMU's C layer (fmi_facade/native).

The layer owns one :class:`Outcome` per instance and offers its address to the slave's
``__init__`` in ``sys._cosim_fmi2_outcome[thread id]``. The slave writes the worst status
and the first reason of each call into it, and its phase; the layer returns that status
to the host and logs the reason, so a refusal is fmi2Error (or fmi2Discard) whatever
pythonfmu returns. Without the layer (a slave created directly in Python), there is no
outcome and the reason goes to pythonfmu's log as before.

The struct is ``struct cosim_outcome`` in ``cosim_fmi2.c``; change both together.
"""
from __future__ import annotations

import ctypes
import sys
import threading

import numpy as np

MESSAGE_SIZE = 2048
OK, WARNING, DISCARD, ERROR, FATAL = range(5)
#: flags per value reference: the layer may serve fmi2GetReal (fmi2SetReal) of it in the
#: step phase straight from the shared values, without calling into Python
SERVE_GET, SERVE_SET = 1, 2


class Outcome(ctypes.Structure):
    _fields_ = [("status", ctypes.c_int32), ("phase", ctypes.c_int32),
                ("terminated", ctypes.c_int32), ("reserved", ctypes.c_int32),
                ("n_values", ctypes.c_uint64), ("values", ctypes.c_void_p),
                ("serve", ctypes.c_void_p),
                ("time", ctypes.c_double), ("kernel", ctypes.c_int64),
                ("context", ctypes.c_void_p), ("generation", ctypes.c_uint64),
                ("native_steps", ctypes.c_uint64), ("plant_step", ctypes.c_void_p),
                ("controller_step", ctypes.c_void_p),
                ("message", ctypes.c_char * MESSAGE_SIZE)]


def claim() -> Outcome | None:
    """The outcome the layer offers to the instance being created on this thread."""
    table = getattr(sys, "_cosim_fmi2_outcome", None)
    address = table.pop(threading.get_ident(), None) if table else None
    return Outcome.from_address(address) if address else None


def share(outcome: Outcome, values: np.ndarray, serve: np.ndarray) -> None:
    """Let the layer read and write ``values`` (float64, one per value reference) where
    ``serve`` (uint8 flags) allows. Both arrays must outlive the instance and never be
    replaced, only written in place."""
    assert values.dtype == np.float64 and values.flags.c_contiguous
    assert serve.dtype == np.uint8 and serve.shape == values.shape
    outcome.serve = serve.ctypes.data
    outcome.n_values = values.size
    outcome.values = values.ctypes.data


def record(outcome: Outcome, status: int, message: str) -> None:
    """Keep the worst status and the first reason of the current call."""
    if not outcome.message:
        outcome.message = message.encode("utf-8", "replace")[: MESSAGE_SIZE - 1]
    if status > outcome.status:
        outcome.status = status
