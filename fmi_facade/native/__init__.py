"""The native helper that makes our pythonfmu FMUs load in non-Python hosts.

:func:`add_python_shim` compiles ``cosim_pyshim.c`` with the system C compiler into
``binaries/linux64/libcosim_pyshim.so`` of an unpacked FMU, for the Python that runs the
build, and makes it a dependency of the FMU's binary with patchelf (``DT_NEEDED``, and
``RUNPATH $ORIGIN`` so that it is found next to the binary). What that bakes in, and so
what a target machine needs: the libpython of this Python (``LIBDIR/INSTSONAME``), and
this Python's executable, whose environment (a virtual environment's ``pyvenv.cfg`` and
site-packages) must hold numpy, scipy, scikit-fem and pythonfmu. See the C source for
what the library does when it is loaded.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

SOURCE = Path(__file__).with_name("cosim_pyshim.c")
LIBRARY = "libcosim_pyshim.so"


class NativeBuildError(RuntimeError):
    """The helper could not be compiled or attached; the message says what is missing."""


def libpython() -> Path:
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    path = Path(sysconfig.get_config_var("LIBDIR") or "") / name
    if not sysconfig.get_config_var("Py_ENABLE_SHARED") or not path.is_file():
        raise NativeBuildError(f"this Python ({sys.executable}) has no shared libpython "
                               f"({path}); non-Python hosts need a Python built with "
                               f"--enable-shared")
    return path


def _tool(name: str) -> str:
    found = shutil.which(name) or shutil.which(name, path=str(Path(sys.executable).parent))
    if not found:
        raise NativeBuildError(f"{name} not found: install it (the C compiler for the "
                               f"helper, or 'pip install patchelf')")
    return found


def add_python_shim(binary: Path) -> Path:
    """Compile the helper next to ``binary`` (an FMU's linux64 .so) and attach it."""
    out = binary.with_name(LIBRARY)
    lib = libpython()
    cc = os.environ.get("CC") or _tool("cc")
    include = sysconfig.get_paths()["include"]
    cmd = [cc, "-shared", "-fPIC", "-O2", "-Wall", "-o", str(out), str(SOURCE),
           f"-I{include}", f'-DCOSIM_LIBPYTHON="{lib}"', f'-DCOSIM_PYTHON="{sys.executable}"',
           f"-L{lib.parent}", f"-Wl,-rpath,{lib.parent}", f"-l:{lib.name}", "-ldl"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode:
        raise NativeBuildError(f"compiling {SOURCE.name} failed: {run.stderr.strip()}")
    patchelf = _tool("patchelf")
    for args in (["--add-needed", LIBRARY], ["--set-rpath", "$ORIGIN"]):
        run = subprocess.run([patchelf, *args, str(binary)], capture_output=True, text=True)
        if run.returncode:
            raise NativeBuildError(f"patchelf {' '.join(args)} failed: {run.stderr.strip()}")
    return out
