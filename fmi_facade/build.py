"""Build an FMU with pythonfmu, then replace its modelDescription.xml with the complete
one generated from the variable table.

The FMU carries the Python packages it needs, pythonfmu's run-time part among them, under
a private package ``resources/<private>/`` (:mod:`fmi_facade.private_names`: pythonfmu
puts ``resources/`` first on ``sys.path`` of the host's process), and a
``resources/fingerprint.txt``: the sha256 of those sources and of the geometry, used to
reuse an FMU that is up to date.
"""
from __future__ import annotations

import ast
import hashlib
import os
import subprocess
import sys
import tempfile
import warnings
import zipfile
from contextlib import contextmanager
from pathlib import Path
from xml.etree import ElementTree

import pythonfmu
from pythonfmu import FmuBuilder

from .model_description import model_description
from .native import python_config
from .private_names import private_name, rewrite_imports
from .variables import SECONDS_PER_DAY, SECONDS_PER_YEAR

FINGERPRINT_ENTRY = "resources/fingerprint.txt"
#: the default experiment: about 31 years, a whole number of its 1-day steps
DEFAULT_STOP = round(31 * SECONDS_PER_YEAR / SECONDS_PER_DAY) * SECONDS_PER_DAY
#: sha256 of the geometry file the FMU was built with, for masters to check
GEOMETRY_ENTRY = "resources/geometry.sha256"

# pythonfmu loads the class from this script; the physics stays in the packages.
# pythonfmu 0.7's findClass() re-executes the script at every fmi2Instantiate and then
# releases the module's globals dict, a borrowed reference it does not own. Without the
# extra reference taken here (one per execution, never released: the script runs once
# more than pythonfmu releases), the dict is freed after a few instances and the host
# later crashes in the garbage collector or at exit (seen here: a segfault in pytest's GC).
SCRIPT = """import fmi_facade.slave as _slave

_slave.hold_reference(globals())  # one per execution: balances pythonfmu's release

from {module} import {name} as _Facade


class {name}(_Facade):
    pass
"""
# An FMU built for a geometry file other than the installed one: the facade's subclass
# for that file, whose text the script carries (every FMU of one process shares the
# host's modules, so the geometry cannot be a module-level setting).
SCRIPT_FOR_GEOMETRY = """import fmi_facade.slave as _slave

_slave.hold_reference(globals())  # one per execution: balances pythonfmu's release

from {module} import {facade} as _Facade

_GEOMETRY_FILE = {geometry!r}


class {name}(_Facade.for_geometry(_GEOMETRY_FILE)):
    pass
"""
#: the geometry file an FMU was built for, when it is not the installed one
GEOMETRY_FILE_ENTRY = "resources/geometry.toml"
_SOURCE_SUFFIXES = {".py", ".toml", ".csv", ".c", ".h"}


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


def interpreter_identity() -> str:
    """The Python an FMU is built for: its folder (a virtual environment is told by where
    its ``python`` lies) and the binary that name resolves to. ``python`` and ``python3``
    of one environment are one interpreter: hashing the name as typed rebuilt the FMUs,
    and so missed the spin-up cache, each time a user switched between ``cosim`` (whose
    script says python3) and ``python -m cosim.cli``."""
    exe = Path(sys.executable)
    return f"{exe.parent}\n{os.path.realpath(exe)}"


def sources_digest(packages: list[Path], extra: str = "", salt: str = "") -> str:
    """The sha256 of ``packages``' sources (the C layer's among them), pythonfmu's version,
    ``extra`` and ``salt``."""
    h = hashlib.sha256(f"pythonfmu {pythonfmu.__version__}\n{extra}\n{salt}".encode())
    for f in source_files(packages):
        h.update(f"{f.parent.name}/{f.name}\n".encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def fingerprint(packages: list[Path], extra: str = "") -> str:
    # the native helper bakes in this Python's paths: another Python means another FMU
    return sources_digest(packages, extra, f"{interpreter_identity()}\n")


def fmu_fingerprint(fmu: Path, entry: str = FINGERPRINT_ENTRY) -> str | None:
    try:
        with zipfile.ZipFile(fmu) as z:
            return z.read(entry).decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


def is_current(fmu: Path, print_: str) -> bool:
    """Whether ``fmu`` was built from these sources (fingerprint ``print_``) with its FMI
    layer, or without it where no C compiler could add it. An FMU left without the layer
    (a machine that had no compiler then; a build whose compiler was interrupted, before
    that stopped the build) is rebuilt once a compiler is there."""
    from .native import c_compiler
    if fmu_fingerprint(fmu) != print_:
        return False
    if not sys.platform.startswith("linux") or c_compiler() is None:
        return True
    try:
        with zipfile.ZipFile(fmu) as z:
            return any(n.endswith("_pythonfmu.so") for n in z.namelist())
    except (OSError, zipfile.BadZipFile):
        return False


#: compiled into the layer with its kernels (fmi_facade/native/cosim_fmi2.c)
STEPPING_MARK = b"cosim-stepping: C kernels"


def stepping_path(fmu: Path) -> str:
    """Which arithmetic the FMU's fmi2DoStep runs, read from its Linux binary: "C
    kernels" (our layer runs them without entering Python), or numpy and why."""
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        layers = [n for n in names if n.startswith("binaries/linux64/") and n.endswith(".so")
                  and not n.endswith("_pythonfmu.so")]
        if not any(n.endswith("_pythonfmu.so") for n in names) or not layers:
            return "numpy (no C layer: built where no C compiler was found; loads in fmpy only)"
        if STEPPING_MARK in z.read(layers[0]):
            return "C kernels (fmi2DoStep runs them in the FMU's C layer, without Python)"
    return "numpy (its C layer predates the kernels: rebuild it)"


def fmu_geometry(fmu: Path) -> str | None:
    """The geometry digest an FMU of ours was built with (None if it does not say)."""
    return fmu_fingerprint(fmu, GEOMETRY_ENTRY)


#: pythonfmu's run-time modules, the only part of it an FMU ships (not its builder)
PYTHONFMU_RUNTIME = ("_version.py", "default_experiment.py", "enums.py", "fmi2slave.py",
                     "logmsg.py", "variables.py")
PYTHONFMU_INIT = '''"""pythonfmu\'s run-time part, as shipped in this FMU (its builder is not)."""
from ._version import __version__
from .enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from .fmi2slave import Fmi2Slave
from .variables import Boolean, Integer, Real, String
from .default_experiment import DefaultExperiment
'''
PYTHON_CONFIG_ENTRY = "resources/python.txt"


def imported_files(entry_modules: list[str], packages: list[Path]) -> set[str]:
    """The files (``pkg/mod.py``, relative to the packages' parent) that ``entry_modules``
    import, directly or not, within ``packages``, with their packages' ``__init__.py``.
    An FMU ships every package one of these files is in, whole (see :func:`_keep`).
    Imports are read with ``ast`` wherever they are (module level, functions)."""
    roots = {Path(p).name: Path(p) for p in packages}

    def file_of(module: str) -> Path | None:
        parts = module.split(".")
        if parts[0] not in roots:
            return None
        base = roots[parts[0]].parent.joinpath(*parts)
        for f in (base.with_suffix(".py"), base / "__init__.py"):
            if f.is_file():
                return f
        return None

    seen: set[Path] = set()
    todo = list(entry_modules)
    while todo:
        module = todo.pop()
        f = file_of(module)
        if f is None or f in seen:
            continue
        seen.add(f)
        parts = module.split(".")
        todo += [".".join(parts[:i]) for i in range(1, len(parts))]  # parent packages
        package = parts if f.name == "__init__.py" else parts[:-1]
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                todo += [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    prefix = package[: len(package) - node.level + 1]
                    base = ".".join(prefix + ([base] if base else []))
                todo.append(base)
                todo += [f"{base}.{a.name}" for a in node.names]  # submodules
    return {next(f.relative_to(r.parent) for r in roots.values() if f.is_relative_to(r))
            .as_posix() for f in seen}


def _keep(name: str, code: set[str]) -> bool:
    """Whether an entry of pythonfmu's raw FMU goes into ours."""
    if name.startswith("binaries/win64/"):
        return False  # pythonfmu's Windows binary, without our layer, never tried
    if not name.startswith("resources/") or not shipped(name):
        return True
    rel = name[len("resources/"):]
    top = rel.split("/")[0]
    if top == "pythonfmu":
        return rel.split("/")[-1] in PYTHONFMU_RUNTIME
    if rel.endswith(".py") and "/" in rel:
        # whole packages, not single modules, as they are installed
        return top in {c.split("/")[0] for c in code}
    if rel.endswith(".c"):
        return False
    if "/" in rel:  # data files (geometry, production) of the packages that are imported
        return any(c.split("/")[0] == top for c in code)
    return True


def build_fmu(facade_module: str, model_identifier: str, packages: list[Path], out_dir: Path,
              model_description: bytes, print_: str, geometry_digest: str,
              geometry_raw: bytes | None = None, computed: dict | None = None) -> Path:
    """Write ``out_dir/<model_identifier>.fmu``; ``print_`` is the build fingerprint;
    ``computed``: {path in a package: bytes} to ship with the packages."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{model_identifier}.fmu"
    code = imported_files([facade_module, "fmi_facade.slave"], packages)
    with tempfile.TemporaryDirectory(prefix="fmubuild_") as tmp:
        tmp = Path(tmp)
        script = tmp / f"{model_identifier}.py"
        if geometry_raw is None:
            script.write_text(SCRIPT.format(module=facade_module, name=model_identifier))
        else:
            # its own model identifier (FACADE_<digest>): FMUs of one process find their
            # class by the script's module name, so two geometries must not share it
            script.write_text(SCRIPT_FOR_GEOMETRY.format(
                module=facade_module, name=model_identifier,
                facade=model_identifier.split("_", 1)[0],
                geometry=geometry_raw.decode("utf-8")))
        raw = FmuBuilder.build_FMU(script, dest=tmp / "raw.fmu", project_files=packages)
        linux = f"binaries/linux64/{model_identifier}.so"
        guid = ElementTree.fromstring(model_description).get("guid")
        layer = _native_layer(raw, linux, model_identifier, tmp, guid, print_)
        private = _Private(private_name(model_identifier, print_),
                           {Path(p).name for p in packages} | {"pythonfmu"},
                           f"resources/{script.name}")
        partial = out_dir / f".{model_identifier}.fmu.partial"
        with zipfile.ZipFile(raw) as src, _Reproducible(partial) as dst:
            for item in src.infolist():
                name = item.filename
                if name in ("modelDescription.xml", FINGERPRINT_ENTRY, GEOMETRY_ENTRY,
                            PYTHON_CONFIG_ENTRY) or not _keep(name, code):
                    continue
                if name == "resources/pythonfmu/__init__.py":
                    continue
                if layer and name == linux:
                    for path in layer:  # the layer as the FMU's binary, pythonfmu's beside it
                        dst.write(path, f"binaries/linux64/{path.name}")
                    continue
                private.write(dst, *private.entry(name, src.read(name)))
            private.write(dst, *private.entry("resources/pythonfmu/__init__.py",
                                              PYTHONFMU_INIT.encode()))
            private.write(dst, *private.package())
            for name, data in (computed or {}).items():
                private.write(dst, *private.entry(f"resources/{name}", data))
            dst.writestr(PYTHON_CONFIG_ENTRY, python_config(sys.executable))
            dst.writestr("modelDescription.xml", model_description)
            dst.writestr(FINGERPRINT_ENTRY, print_ + "\n")
            dst.writestr(GEOMETRY_ENTRY, geometry_digest + "\n")
            if geometry_raw is not None:
                dst.writestr(GEOMETRY_FILE_ENTRY, geometry_raw)
            for name, data in _compiled(private.modules).items():
                dst.writestr(name, data)
        partial.replace(target)  # atomic: a reader never sees half an FMU
    return target


class _Reproducible:
    """An FMU archive whose bytes depend on its entries alone: written in name order, each
    with one fixed time and mode, so two builds of the same sources are the same file
    (zipfile stamps every entry with the time of the build, and pythonfmu's order is
    that of its folder walk). ``write`` and ``writestr`` as :class:`zipfile.ZipFile`'s."""

    DATE_TIME = (2020, 1, 1, 0, 0, 0)

    def __init__(self, path: Path):
        self.path, self.entries = path, {}

    def __enter__(self):
        return self

    def writestr(self, name: str, data: bytes | str) -> None:
        self.entries[name] = data.encode() if isinstance(data, str) else bytes(data)

    def write(self, path: Path, name: str) -> None:
        self.writestr(name, Path(path).read_bytes())

    def __exit__(self, kind, exc, tb):
        if kind is not None:
            return
        with zipfile.ZipFile(self.path, "w", zipfile.ZIP_DEFLATED) as archive:
            for name in sorted(self.entries):
                info = zipfile.ZipInfo(name, self.DATE_TIME)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = (0o755 if name.endswith(".so") else 0o644) << 16
                archive.writestr(info, self.entries[name])


_COMPILE = """
import pickle, sys
from importlib._bootstrap_external import _code_to_hash_pyc
from importlib.util import cache_from_source, source_hash
sources = pickle.load(sys.stdin.buffer)
out = {cache_from_source(name): bytes(_code_to_hash_pyc(
    compile(source, name, "exec", dont_inherit=True), source_hash(source), True))
    for name, source in sorted(sources.items())}
sys.stdout.buffer.write(pickle.dumps(out))
"""


def _compiled(sources: dict[str, bytes]) -> dict[str, bytes]:
    """The ``__pycache__`` entries of the shipped modules, compiled for this Python (the
    one the FMU is built for): an FMU is extracted afresh for every run, so without them
    every run compiled the FMU's modules again (0.18 s of a 2.5 s ``cosim run``, measured
    2026-12-22). Checked against the source's hash, not its time, which extraction sets.
    Compiled in a fresh interpreter with a fixed hash seed: the bytecode of a set literal
    follows the string hashes, which differ from process to process, and so did the
    FMU's bytes (4 of its modules, between two builds)."""
    import os
    import pickle
    import subprocess
    env = dict(os.environ, PYTHONHASHSEED="0")
    done = subprocess.run([sys.executable, "-I", "-c", _COMPILE], input=pickle.dumps(sources),
                          capture_output=True, env=env, check=True)
    return pickle.loads(done.stdout)


class _Private:
    """The FMU's packages under its private name (:mod:`fmi_facade.private_names`):
    ``resources/<package>/...`` becomes ``resources/<private>/<package>/...``, and the
    absolute imports of those packages, in them and in pythonfmu's script, name it."""

    def __init__(self, name: str, packages: set[str], script: str):
        self.name, self.packages, self.script = name, packages, script
        #: {entry: source} of the private modules, for their bytecode (:func:`_compiled`)
        self.modules: dict[str, bytes] = {}

    def entry(self, name: str, data: bytes) -> tuple[str, bytes]:
        parts = name.split("/")
        moved = parts[0] == "resources" and len(parts) > 2 and parts[1] in self.packages
        if moved:
            name = "/".join(["resources", self.name, *parts[1:]])
        if (moved or name == self.script) and name.endswith(".py"):
            data = rewrite_imports(data.decode("utf-8"), self.packages, self.name).encode()
        return name, data

    def write(self, archive, name: str, data: bytes) -> None:
        """``name`` into the FMU; a private module's source is kept for its bytecode."""
        archive.writestr(name, data)
        if name.startswith(f"resources/{self.name}/") and name.endswith(".py"):
            self.modules[name] = data

    def package(self) -> tuple[str, bytes]:
        return (f"resources/{self.name}/__init__.py",
                b'"""This FMU\'s own copy of the packages it runs, under a name of its own so '
                b'that\nthey neither shadow nor take the host\'s (fmi_facade.private_names)."""\n')


def _native_layer(raw: Path, linux_binary: str, identifier: str, tmp: Path, guid: str,
                  print_: str):
    """(our layer, pythonfmu's binary renamed), or None with a warning when the layer
    cannot be compiled here: the FMU then has pythonfmu's binary alone, which loads in
    fmpy only and reports refusals as logged errors under fmi2OK. The layer knows the
    FMU's GUID and fingerprint, to refuse another FMU's modelDescription or resources."""
    from .native import NativeBuildError, add_layer
    if not sys.platform.startswith("linux"):
        return None
    folder = tmp / "linux64"
    folder.mkdir()
    inner = folder / f"{identifier}_pythonfmu.so"
    with zipfile.ZipFile(raw) as z:
        inner.write_bytes(z.read(linux_binary))
    try:
        return add_layer(folder, identifier, guid, print_), inner
    except NativeBuildError as exc:
        warnings.warn(f"{identifier}: built without its FMI layer ({exc}); it will load in "
                      f"fmpy only", stacklevel=3)
        return None


def retarget(fmu: str | Path, python: str | Path) -> Path:
    """Point a built FMU at another interpreter (``resources/python.txt``: ``python =``
    that interpreter, and the build-time one removed), after checking that it is the
    right version and imports what the FMU needs. Rewrites the FMU in place, atomically."""
    from .native import MODULES, python_config
    fmu, python = Path(fmu), Path(python)
    if not fmu.is_file():
        raise FileNotFoundError(f"{fmu}: no such FMU")
    exe = python if python.is_absolute() else Path.cwd() / python
    minor = f"{sys.version_info[0]}.{sys.version_info[1]}"
    with zipfile.ZipFile(fmu) as z:
        if PYTHON_CONFIG_ENTRY not in z.namelist():
            raise ValueError(f"{fmu}: not an FMU of this toolkit with a {PYTHON_CONFIG_ENTRY} "
                             f"(rebuild it with 'cosim build')")
        check = ("import sys, importlib; v = '%d.%d' % sys.version_info[:2]; "
                 f"assert v == '{minor}', 'it is Python ' + v + ', the FMU needs {minor}'; "
                 f"[importlib.import_module(m) for m in {list(MODULES)!r}]")
        try:
            run = subprocess.run([str(exe), "-c", check], capture_output=True, text=True,
                                 timeout=300)
        except OSError as exc:
            raise ValueError(f"--python {python}: cannot run it ({exc.strerror})") from None
        if run.returncode:
            last = (run.stderr.strip().splitlines() or ["it failed"])[-1]
            raise ValueError(f"--python {python}: {last}")
        partial = fmu.with_name(f".{fmu.name}.partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in z.infolist():
                if item.filename != PYTHON_CONFIG_ENTRY:
                    dst.writestr(item, z.read(item.filename))
            dst.writestr(PYTHON_CONFIG_ENTRY, python_config(None, str(exe)))
    partial.replace(fmu)
    return fmu


def build_if_stale(facade_module: str, model_identifier: str, table_factory, description: str,
                   packages: list[Path], out_dir: str | Path, force: bool = False,
                   geometry_digest: str = "", geometry_raw: bytes | None = None,
                   computed=None) -> Path:
    """``out_dir/<model_identifier>.fmu``, rebuilt only when its sources changed.

    ``table_factory()`` gives the variable table; it is called only when building.
    ``geometry_raw``: the bytes of a geometry file other than the installed one, which
    the FMU then carries (its script and ``resources/geometry.toml``). ``computed()``:
    {path in a package: bytes}, files the build computes from the sources and ships in
    the packages (so that the FMU need not compute them again at each instantiation)."""
    target = Path(out_dir) / f"{model_identifier}.fmu"
    print_ = fingerprint(packages, extra=model_identifier + (
        "" if geometry_raw is None else ":" + geometry_digest))
    if not force and is_current(target, print_):
        return target
    with _building(Path(out_dir)):
        # another process may have built it while this one waited for the folder
        if not force and is_current(target, print_):
            return target
        xml = model_description(table_factory(), model_identifier, description, print_,
                                default_step=SECONDS_PER_DAY, default_stop=DEFAULT_STOP,
                                generation_tool=f"induced-seismicity toolkit (pythonfmu "
                                                f"{pythonfmu.__version__} + fmi_facade)")
        return build_fmu(facade_module, model_identifier, packages, Path(out_dir), xml,
                         print_, geometry_digest, geometry_raw,
                         computed() if computed else {})


@contextmanager
def _building(out_dir: Path):
    """One build at a time in ``out_dir``, across processes (an flock on a lock file):
    runs started together in one folder wrote the same partial FMU, and all but one
    failed ("No such file or directory: 'fmus/.ReservoirPlant.fmu.partial'"). Where
    fcntl is missing (Windows) or the file system has no locks, builds are not serialised."""
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:
        yield
        return
    with open(out_dir / ".build.lock", "a") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        except OSError:  # a file system without locks (some network mounts): unserialised
            pass
        yield
