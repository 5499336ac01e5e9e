"""The FMU's binary: our thin FMI 2.0 layer in front of pythonfmu's.

:func:`add_layer` compiles ``cosim_fmi2.c`` with the system C compiler into
``binaries/linux64/<identifier>.so`` and ships pythonfmu's binary beside it as
``<identifier>_pythonfmu.so``, which the layer loads and forwards to. The layer links no
libpython: it finds a Python at fmi2Instantiate (see the C source for the order) and
maps what our slave records to real FMI statuses. Nothing here needs patchelf: the
interpreter, and so the libpython, is chosen on the target machine, which no
``DT_NEEDED`` entry fixed at build time can do.

:func:`python_config` is the text of ``resources/python.txt``, the file the layer reads.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
from pathlib import Path

SOURCE = Path(__file__).with_name("cosim_fmi2.c")
#: the steps in C (kernels.h), compiled into the layer and, for the tests, on their own
KERNEL_SOURCES = (SOURCE.with_name("plant_kernel.c"), SOURCE.with_name("controller_kernel.c"))
#: compiled with it: the check that no other user can replace the Python it runs, and
#: the kernels
SOURCES = (SOURCE, SOURCE.with_name("trusted_path.c"), *KERNEL_SOURCES)
#: -ffp-contract=off: no fused multiply-add, so a kernel's arithmetic is the same
#: wherever the FMU runs; no -march, since an FMU moves between machines
OPTIMISE = ("-O3", "-ffp-contract=off")
#: what the FMU's code imports that the FMU does not ship (pythonfmu's run-time part is
#: shipped, under the FMU's private package name: fmi_facade.private_names)
MODULES = ("numpy", "scipy", "skfem")
#: what fmi2Instantiate imports in the interpreter it runs on: not skfem, which the FMU's
#: code imports only to assemble a mesh the FMU does not carry (its build stores the
#: default level, reservoir.fem.built_discretization); importing it cost every
#: instantiation 40 ms
HOST_MODULES = ("numpy", "scipy")
CONFIG = "python.txt"


class NativeBuildError(RuntimeError):
    """The layer could not be compiled; the message says what is missing."""


def c_compiler() -> str | None:
    """The compiler :func:`add_layer` uses: $CC, else cc on PATH or beside this Python;
    None if there is none."""
    return os.environ.get("CC") or shutil.which("cc") or \
        shutil.which("cc", path=str(Path(sys.executable).parent))


def add_layer(folder: Path, identifier: str, guid: str, fingerprint: str,
              modules=MODULES) -> Path:
    """Compile the layer as ``folder/<identifier>.so``; pythonfmu's binary must already be
    ``folder/<identifier>_pythonfmu.so``. ``guid`` (the modelDescription's) and
    ``fingerprint`` (``resources/fingerprint.txt``) are compiled in: fmi2Instantiate
    refuses another GUID and another FMU's or build's resources."""
    if not re.fullmatch(r"\{[0-9a-f-]{36}\}", guid) or not re.fullmatch(r"[0-9a-f]{64}",
                                                                        fingerprint):
        raise ValueError(f"{identifier}: GUID {guid!r} or fingerprint {fingerprint!r} is "
                         f"not of the form the FMU builder writes")
    out = Path(folder) / f"{identifier}.so"
    cc = c_compiler()
    if cc is None:
        raise NativeBuildError("cc not found: install a C compiler (cc) to build the FMU's "
                               "binary")
    include = sysconfig.get_paths()["include"]
    cmd = [cc, "-shared", "-fPIC", *OPTIMISE, "-Wall", "-Wno-unused-parameter", "-Wno-format-truncation",
           "-fvisibility=hidden", "-pthread", "-o", str(out), *map(str, SOURCES), f"-I{include}",
           f'-DCOSIM_IDENTIFIER="{identifier}"', f'-DCOSIM_MODULES="{" ".join(modules)}"',
           f'-DCOSIM_HOST_MODULES="{" ".join(m for m in modules if m in HOST_MODULES)}"',
           f'-DCOSIM_GUID="{guid}"', f'-DCOSIM_FINGERPRINT="{fingerprint}"', "-ldl", "-lm"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode < 0:  # killed (a Ctrl-C reaches the compiler too): not "no compiler"
        raise RuntimeError(f"compiling {SOURCE.name}: the C compiler was stopped by "
                           f"{signal.Signals(-run.returncode).name}; no FMU was written")
    if run.returncode:
        raise NativeBuildError(f"compiling {SOURCE.name} failed: {run.stderr.strip()}")
    return out


def python_config(build_python: str | None = None, python: str | None = None,
                  modules=MODULES) -> str:
    """``resources/python.txt``: which Python the FMU runs on in a host that is not a
    Python program, and the documented search order."""
    minor = f"{sys.version_info[0]}.{sys.version_info[1]}"
    return f"""\
# Which Python runs this FMU in a host that is not a Python program (a C program, ecos).
# In a Python host (fmpy) the running interpreter is used, and fmi2Instantiate fails with
# one log line if it cannot import {", ".join(modules)}.
#
# Elsewhere fmi2Instantiate takes the first of, in this order, that is Python {minor} (the
# FMU's binary is compiled for it) and imports {", ".join(modules)}:
#   1. build:  the interpreter that built the FMU;
#   2. python: an interpreter you choose; edit the line below, or run
#              cosim retarget FMU.fmu --python /path/to/python3
#   3. python3, then python{minor}, in each directory of the host's PATH.
# One that another local user could have put there is never run: the file, or a folder
# above it, writable by every user (a folder with the sticky bit, as /tmp, is fine), or
# owned by neither the host's user nor root.
# Each is checked in a child process before it is started. If none qualifies,
# fmi2Instantiate returns NULL after one log line saying what each one lacks.
# No environment variable is needed.
build = {build_python or ""}
python = {python or ""}
"""


def kernel_steps(folder: Path, extra=()) -> dict:
    """{"plant": step, "controller": step}: the kernels of :func:`kernel_library` as ctypes
    functions (:func:`fmi_facade.kernels.step_function`)."""
    import ctypes

    from ..kernels import step_function
    lib = ctypes.CDLL(str(kernel_library(folder, extra)))
    return {name: step_function(ctypes.cast(getattr(lib, f"cosim_{name}_step"),
                                            ctypes.c_void_p).value)
            for name in ("plant", "controller")}


def kernel_library(folder: Path, extra=()) -> Path:
    """The kernels alone as ``folder/kernels.so``, compiled as in the layer (``extra``:
    more flags): for the tests that run them against the numpy model without an FMU."""
    cc = c_compiler()
    if cc is None:
        raise NativeBuildError("cc not found: the kernels need a C compiler")
    out = Path(folder) / "kernels.so"
    cmd = [cc, "-shared", "-fPIC", *OPTIMISE, *extra, "-Wall", "-o", str(out),
           *map(str, KERNEL_SOURCES), "-lm"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode:
        raise NativeBuildError(f"compiling the kernels failed: {run.stderr.strip()}")
    return out
