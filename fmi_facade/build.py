"""Build an FMU with pythonfmu, then replace its modelDescription.xml with the complete
one generated from the variable table.

The FMU carries the Python packages it needs under ``resources/`` (pythonfmu puts that
folder first on ``sys.path``) and a ``resources/fingerprint.txt``: the sha256 of those
sources and of the geometry, used to reuse an FMU that is up to date.
"""
from __future__ import annotations

import hashlib
import sys
import tempfile
import warnings
import zipfile
from pathlib import Path

import pythonfmu
from pythonfmu import FmuBuilder

from .model_description import model_description
from .variables import SECONDS_PER_DAY, SECONDS_PER_YEAR

FINGERPRINT_ENTRY = "resources/fingerprint.txt"
#: sha256 of the geometry file the FMU was built with, for masters to check
GEOMETRY_ENTRY = "resources/geometry.sha256"

# pythonfmu loads the class from this script; the physics stays in the packages.
# pythonfmu 0.7's findClass() re-executes the script at every fmi2Instantiate and then
# releases the module's globals dict, a borrowed reference it does not own. Without the
# extra reference taken here, the dict is freed after a few instances and the host later
# crashes in the garbage collector or at exit (seen here: a segfault in pytest's GC).
SCRIPT = """import fmi_facade.slave as _slave

_slave.hold_reference(globals())  # one per execution: balances pythonfmu's release

from {module} import {name} as _Facade


class {name}(_Facade):
    pass
"""
_SOURCE_SUFFIXES = {".py", ".toml", ".csv", ".c"}


def shipped(name: str) -> bool:
    """Whether a package file goes into an FMU: not the docs (``*.md``) nor the reference
    results (``*_ref.csv``), which describe an FMU and would only make it stale."""
    return not (name.endswith(".md") or name.endswith("_ref.csv"))


def source_files(packages: list[Path]) -> list[Path]:
    files = []
    for pkg in packages:
        files += [f for f in sorted(Path(pkg).rglob("*"))
                  if f.suffix in _SOURCE_SUFFIXES and "__pycache__" not in f.parts
                  and shipped(f.name)]
    return files


def fingerprint(packages: list[Path], extra: str = "") -> str:
    # the native helper bakes in this Python's paths: another Python means another FMU
    h = hashlib.sha256(f"pythonfmu {pythonfmu.__version__}\n{extra}\n{sys.executable}\n"
                       .encode())
    for f in source_files(packages):
        h.update(f"{f.parent.name}/{f.name}\n".encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def fmu_fingerprint(fmu: Path, entry: str = FINGERPRINT_ENTRY) -> str | None:
    try:
        with zipfile.ZipFile(fmu) as z:
            return z.read(entry).decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


def fmu_geometry(fmu: Path) -> str | None:
    """The geometry digest an FMU of ours was built with (None if it does not say)."""
    return fmu_fingerprint(fmu, GEOMETRY_ENTRY)


def build_fmu(facade_module: str, model_identifier: str, packages: list[Path], out_dir: Path,
              model_description: bytes, print_: str, geometry_digest: str) -> Path:
    """Write ``out_dir/<model_identifier>.fmu``; ``print_`` is the build fingerprint."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{model_identifier}.fmu"
    with tempfile.TemporaryDirectory(prefix="fmubuild_") as tmp:
        tmp = Path(tmp)
        script = tmp / f"{model_identifier}.py"
        script.write_text(SCRIPT.format(module=facade_module, name=model_identifier))
        raw = FmuBuilder.build_FMU(script, dest=tmp / "raw.fmu", project_files=packages)
        linux = f"binaries/linux64/{model_identifier}.so"
        shim = _native_shim(raw, linux, tmp)
        partial = out_dir / f".{model_identifier}.fmu.partial"
        with zipfile.ZipFile(raw) as src, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                if item.filename in ("modelDescription.xml", FINGERPRINT_ENTRY, GEOMETRY_ENTRY) \
                        or not shipped(item.filename):
                    continue
                if shim and item.filename == linux:
                    dst.writestr(item, shim[0].read_bytes())  # the patched binary
                    continue
                dst.writestr(item, src.read(item.filename))
            if shim:
                dst.write(shim[1], f"binaries/linux64/{shim[1].name}")
            dst.writestr("modelDescription.xml", model_description)
            dst.writestr(FINGERPRINT_ENTRY, print_ + "\n")
            dst.writestr(GEOMETRY_ENTRY, geometry_digest + "\n")
        partial.replace(target)  # atomic: a reader never sees half an FMU
    return target


def _native_shim(raw: Path, linux_binary: str, tmp: Path):
    """(patched binary, helper library), or None with a warning when the helper cannot
    be built here: the FMU then runs in Python hosts (fmpy) only."""
    from .native import NativeBuildError, add_python_shim
    if not sys.platform.startswith("linux"):
        return None
    binary = tmp / Path(linux_binary).name
    with zipfile.ZipFile(raw) as z:
        binary.write_bytes(z.read(linux_binary))
    try:
        return binary, add_python_shim(binary)
    except NativeBuildError as exc:
        warnings.warn(f"{Path(linux_binary).name}: built without the helper for non-Python "
                      f"hosts ({exc}); it will load in fmpy only", stacklevel=3)
        return None


def build_if_stale(facade_module: str, model_identifier: str, table_factory, description: str,
                   packages: list[Path], out_dir: str | Path, force: bool = False,
                   geometry_digest: str = "") -> Path:
    """``out_dir/<model_identifier>.fmu``, rebuilt only when its sources changed.

    ``table_factory()`` gives the variable table; it is called only when building."""
    target = Path(out_dir) / f"{model_identifier}.fmu"
    print_ = fingerprint(packages, extra=model_identifier)
    if not force and fmu_fingerprint(target) == print_:
        return target
    xml = model_description(table_factory(), model_identifier, description, print_,
                            default_step=SECONDS_PER_DAY, default_stop=31 * SECONDS_PER_YEAR,
                            generation_tool=f"induced-seismicity toolkit (pythonfmu "
                                            f"{pythonfmu.__version__} + fmi_facade)")
    return build_fmu(facade_module, model_identifier, packages, Path(out_dir), xml, print_,
                     geometry_digest)
