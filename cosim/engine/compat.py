"""Every workaround for fmpy 0.3 and pythonfmu 0.7 in one place, each with its reason.

Nothing else in the master reaches into fmpy's or pythonfmu's internals; when either
library changes, this is the file to revisit.
"""
from __future__ import annotations

import atexit
import ctypes
import shutil
import sys
from pathlib import Path

import pythonfmu  # noqa: F401  (see below)
from fmpy import extract
from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE

# The FMU allocates through the host's callbacks. fmpy's default callbacks are Python
# functions: every allocation would then re-enter Python from inside an FMI call. glibc's
# calloc and free, taken from the running process, are what a C host passes.
_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


def memory_callbacks():
    """(allocateMemory, freeMemory) for fmi2CallbackFunctions."""
    return fmi2CallbackAllocateMemoryTYPE(_libc.calloc), fmi2CallbackFreeMemoryTYPE(_libc.free)


# pythonfmu's binary puts the FMU's resources/ on sys.path and imports from it. Our FMUs
# ship only pythonfmu's run-time part there (fmi_facade.build), so the installed pythonfmu
# is imported first: otherwise, in a process that had not imported it yet (a sweep
# worker), the FMU's copy wins and a later `from pythonfmu import FmuBuilder` fails.

_EXTRACTED: list[str] = []


def extracted() -> int:
    """How many FMU folders this process has extracted (for :func:`remove_extracted`)."""
    return len(_EXTRACTED)


def remove_extracted(since: int = 0) -> None:
    """The folders extracted since there were ``since``, removed now, for a process that
    runs no exit handler: a sweep's worker ends with ``os._exit`` (forked) or is killed
    (a Dask cluster's close), and left three folders a sample behind. Their instances
    must be freed; a library still mapped keeps its pages on Linux once its file is
    gone."""
    for folder in _EXTRACTED[since:]:
        shutil.rmtree(folder, ignore_errors=True)
    del _EXTRACTED[since:]


atexit.register(remove_extracted)  # every folder, at the exit of a process that runs it


def extract_fresh(fmu: Path) -> str:
    """A fresh folder for every instance: loading a pythonfmu binary again from the path
    of one already freed in this process segfaults at fmi2Instantiate (its PyState
    statics survive the dlclose; seen here every time). The folders are removed at exit,
    not at close, because the library stays mapped."""
    folder = extract(str(fmu))
    _EXTRACTED.append(folder)
    return folder


def forget_resources(unzip_dir: str) -> None:
    """pythonfmu puts the FMU's resources folder on sys.path at fmi2Instantiate and never
    takes it off: without this, sys.path (and every later import) grows per instance."""
    resources = str(Path(unzip_dir) / "resources")
    sys.path[:] = [p for p in sys.path if p.rstrip("/") != resources]


def raw_function(fmu, name: str):
    """The ctypes fmi2 function of an fmpy FMU2Slave, without fmpy's per-call wrapper
    (argument conversion and logging cost microseconds; the stepping loop calls it with
    preallocated ctypes arrays). fmpy keeps them in the private ``_functions``."""
    return fmu._functions[name]
