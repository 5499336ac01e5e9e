"""The import graph of the packages: the layering docs/design.md promises, checked on the source.

Every ``.py`` file of the packages below is parsed with :mod:`ast`, and every ``import``
and ``from ... import`` node is collected, wherever it is (module level, inside functions,
under ``if TYPE_CHECKING``). Relative imports are resolved to absolute module names. The
rules are on direct imports, one test each; a failure lists ``file:line`` and the import.

  reservoir        the shared domain: no FMU package, no master, no FMI library
  plant_fmu, controller_fmu, signals_fmu
                   no FMU package imports another one, nor the master
  numerics         every module of reservoir, plant_fmu and controller_fmu except the FMI
                   layer (NUMERICS_EXCEPTIONS) imports neither fmi_facade nor an FMI library
  fmi_facade       the shared FMI layer knows no particular FMU and no master
  cosim/optimal    numerics on the plant model only
  cosim's parts    engine imports no studies and no cli; results import no engine, studies or
                   cli; scenarios import none of the other parts; studies import no cli; the
                   shared modules at cosim/'s top (files, forked, ...) import no part; only
                   the cli imports the cli
and pyproject.toml lists every package folder, so that ``pip install .`` installs them all.
"""
from __future__ import annotations

import ast
from dataclasses import dataclass
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("reservoir", "plant_fmu", "controller_fmu", "signals_fmu", "fmi_facade", "cosim")
FMI_LIBRARIES = ("pythonfmu", "fmpy")

#: The FMI layer of the numerics packages, allowed to import fmi_facade and pythonfmu.
NUMERICS_EXCEPTIONS = {
    # plant_fmu has no separate table module: its variable table (plant_table) lives in
    # the facade, fmu.py, beside the ReservoirPlant class that registers it
    "plant_fmu/fmu.py",      # the ReservoirPlant facade and its variable table
    "plant_fmu/build.py",    # build_plant_fmu: pythonfmu through fmi_facade.build
    "controller_fmu/fmu.py",    # the SuperTwistingController facade
    "controller_fmu/build.py",  # build_controller_fmu
    "controller_fmu/table.py",  # the controller's FMI variable table (fmi_facade.variables)
    # the steps in C that the FMUs' layer runs, pointed at the slaves' buffers
    "plant_fmu/kernel.py",
    "controller_fmu/kernel.py",
}


@dataclass(frozen=True)
class Import:
    file: str    # relative to the repository root, e.g. "plant_fmu/model.py"
    line: int
    module: str  # absolute name of the imported module ("from a import b" gives "a")
    names: tuple[str, ...]  # the names of "from a import b, c"; () for "import a"
    in_function: bool

    @property
    def top(self) -> str:
        return self.module.split(".")[0]

    def targets(self) -> tuple[str, ...]:
        """``module`` and, for a from-import, ``module.name`` (a name may be a submodule,
        as in ``from fmi_facade import state_blob``)."""
        return (self.module,) + tuple(f"{self.module}.{n}" for n in self.names)

    def __str__(self) -> str:
        what = f"from {self.module} import {', '.join(self.names)}" if self.names \
            else f"import {self.module}"
        return f"{self.file}:{self.line}: {what}"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def resolve(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    """The absolute module of ``from <dots><name> import ...`` inside ``module``."""
    if node.level == 0:
        return node.module
    package = module.split(".") if is_package else module.split(".")[:-1]
    if node.level - 1 > len(package) - 1:
        raise ValueError(f"{module}: relative import beyond the top-level package")
    base = package[:len(package) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


class _Collector(ast.NodeVisitor):
    def __init__(self, file: str, module: str, is_package: bool):
        self.file, self.module, self.is_package = file, module, is_package
        self.depth = 0
        self.found: list[Import] = []

    def _function(self, node):
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _function

    def visit_Import(self, node: ast.Import):
        for alias in node.names:
            self.found.append(Import(self.file, node.lineno, alias.name, (), self.depth > 0))

    def visit_ImportFrom(self, node: ast.ImportFrom):
        self.found.append(Import(self.file, node.lineno,
                                 resolve(node, self.module, self.is_package),
                                 tuple(a.name for a in node.names), self.depth > 0))


def imports_of(path: Path) -> list[Import]:
    collector = _Collector(path.relative_to(ROOT).as_posix(), module_name(path),
                           path.name == "__init__.py")
    collector.visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
    return collector.found


def python_files(package: str) -> list[Path]:
    return sorted(f for f in (ROOT / package).rglob("*.py") if "__pycache__" not in f.parts)


@cache
def imports(package: str) -> tuple[Import, ...]:
    return tuple(i for f in python_files(package) for i in imports_of(f))


def offending(packages, forbidden, files=lambda i: True) -> list[Import]:
    return [i for p in packages for i in imports(p) if i.top in forbidden and files(i)]


def report(rule: str, bad: list[Import]) -> str:
    return f"{rule}; {len(bad)} offending import(s):\n" + "\n".join(f"  {i}" for i in bad)


# ----- the walker itself ------------------------------------------------------------------

def test_walker_finds_module_level_and_function_level_imports():
    model = [i for i in imports("plant_fmu") if i.file == "plant_fmu/model.py"]
    assert any(i.module == "reservoir.fem" and "discretization" in i.names and not i.in_function
               for i in model), model
    assert any(i.module == "plant_fmu.diffusion" for i in model), "relative import unresolved"
    # controller_fmu/build.py imports its table inside a nested function, relatively
    build = [i for i in imports("controller_fmu") if i.file == "controller_fmu/build.py"]
    assert any(i.module == "controller_fmu.table" and i.in_function for i in build), build
    # "from . import fmu" in plant_fmu/build.py names the submodule plant_fmu.fmu
    assert any("plant_fmu.fmu" in i.targets() for i in imports("plant_fmu")
               if i.file == "plant_fmu/build.py")
    # and "import x" forms: the FMU layer does import the FMI library
    assert any(i.module == "pythonfmu" for i in imports("fmi_facade"))


def test_walker_reads_every_package_and_the_exceptions_exist():
    for package in PACKAGES:
        assert python_files(package), f"no Python files under {ROOT / package}"
        assert imports(package), f"no imports found in {package}"
    assert "reservoir/fem.py" in {f.relative_to(ROOT).as_posix()
                                  for f in python_files("reservoir")}
    for exception in NUMERICS_EXCEPTIONS:  # a renamed file must not widen the exceptions
        assert (ROOT / exception).is_file(), exception


def test_resolve_relative_imports():
    def tree(src):
        return ast.parse(src).body[0]
    assert resolve(tree("from .fem import x"), "reservoir.regions", False) == "reservoir.fem"
    assert resolve(tree("from . import fmu"), "plant_fmu.build", False) == "plant_fmu"
    assert resolve(tree("from .native import y"), "fmi_facade", True) == "fmi_facade.native"
    assert resolve(tree("from ..a import b"), "p.q.r", False) == "p.a"


# ----- the rules --------------------------------------------------------------------------

def test_reservoir_imports_no_fmu_master_or_fmi_library():
    forbidden = ("plant_fmu", "controller_fmu", "signals_fmu", "fmi_facade", "cosim") \
        + FMI_LIBRARIES
    bad = offending(["reservoir"], forbidden)
    assert not bad, report(f"reservoir must not import {', '.join(forbidden)}", bad)


def test_fmu_packages_do_not_import_each_other_or_the_master():
    fmus = ("plant_fmu", "controller_fmu", "signals_fmu")
    bad = [i for p in fmus for i in offending([p], [q for q in fmus if q != p] + ["cosim"])]
    assert not bad, report("an FMU package imports another FMU package or cosim", bad)


def test_numerics_modules_import_no_fmi_code():
    forbidden = ("fmi_facade",) + FMI_LIBRARIES
    bad = offending(["reservoir", "plant_fmu", "controller_fmu"], forbidden,
                    files=lambda i: i.file not in NUMERICS_EXCEPTIONS)
    assert not bad, report(f"numerics modules must not import {', '.join(forbidden)} "
                           f"(FMI layer: {', '.join(sorted(NUMERICS_EXCEPTIONS))})", bad)


def test_fmi_facade_knows_no_particular_fmu_nor_the_master():
    forbidden = ("plant_fmu", "controller_fmu", "signals_fmu", "cosim")
    bad = offending(["fmi_facade"], forbidden)
    assert not bad, report(f"fmi_facade must not import {', '.join(forbidden)}", bad)


def test_the_optimal_operation_numerics_import_no_fmi_code_and_no_master():
    """cosim/optimal is pure numerics on the plant model: no FMI library, no FMI layer,
    and nothing of the master around it (the command's glue is cosim/engine/optimise.py)."""
    optimal = [i for i in imports("cosim") if i.file.startswith("cosim/optimal/")]
    assert optimal, "no imports found in cosim/optimal"
    bad = [i for i in optimal if i.top in ("fmi_facade", "controller_fmu") + FMI_LIBRARIES
           or (i.top == "cosim" and not i.module.startswith("cosim.optimal"))
           or i.module.startswith("plant_fmu") and i.module != "plant_fmu.model"]
    assert not bad, report("cosim/optimal may import numpy, scipy and plant_fmu.model only",
                           bad)


# ----- the parts of cosim -----------------------------------------------------------------

PARTS = ("engine", "scenarios", "results", "studies", "optimal", "cli")
#: what each part must not import (besides itself); the shared top modules import no part
PART_FORBIDS = {
    "engine": ("studies", "cli"),
    "results": ("engine", "studies", "cli"),
    "scenarios": ("engine", "results", "studies", "cli", "optimal"),
    "studies": ("cli",),
    "optimal": ("engine", "scenarios", "results", "studies", "cli"),
    "cli": (),  # the top: it may import every part
    "": PARTS,  # cosim/files.py, forked.py, interrupt.py, messages.py, write_errors.py
}


def part_of_file(file: str) -> str | None:
    """"engine" for cosim/engine/x.py, "" for a shared module at cosim/'s top, None for
    cosim/__init__.py (the public API, which names the parts lazily)."""
    parts = Path(file).parts
    if parts[0] != "cosim" or file == "cosim/__init__.py":
        return None
    return parts[1] if len(parts) > 2 else ""


def part_of_module(module: str) -> str | None:
    names = module.split(".")
    if names[0] != "cosim" or len(names) < 2:
        return None
    return names[1] if names[1] in PARTS else ""


def test_cosim_is_made_of_the_parts_and_the_shared_modules():
    folders = {f.parent.relative_to(ROOT / "cosim").as_posix() for f in python_files("cosim")}
    assert {f.split("/")[0] for f in folders} == {"."} | set(PARTS), folders
    top = {f.stem for f in (ROOT / "cosim").glob("*.py")} - {"__init__"}
    assert top == {"files", "forked", "interrupt", "messages", "write_errors"}, top


def test_the_parts_of_cosim_import_only_downwards():
    bad = []
    for i in imports("cosim"):
        part = part_of_file(i.file)
        if part is None:
            continue
        targets = {part_of_module(t) for t in i.targets()} - {None}
        # "from cosim import x" names the part of x, not the package
        if i.module == "cosim" and i.names:
            targets = {part_of_module(f"cosim.{n}") for n in i.names}
        if any(t in PART_FORBIDS[part] and t != part for t in targets):
            bad.append(i)
    assert not bad, report("a part of cosim imports one it must not (engine: no studies or "
                           "cli; results: no engine; scenarios: no other part; shared "
                           "modules: no part)", bad)


def test_the_rules_of_the_parts_catch_an_upward_import():
    i = Import("cosim/results/plots.py", 1, "cosim.engine.fmus", ("model_identifier",), True)
    assert part_of_file(i.file) == "results" and part_of_module(i.module) == "engine"
    assert "engine" in PART_FORBIDS["results"]
    assert part_of_file("cosim/files.py") == "" and part_of_module("cosim.files") == ""


def test_pyproject_lists_every_package_folder():
    """setuptools installs the packages it is told: cosim.optimal was left out of the list
    once, so `pip install .` gave a cosim whose optimal scenarios failed to import."""
    import tomllib
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    folders = {f.parent.relative_to(ROOT).as_posix().replace("/", ".")
               for package in PACKAGES for f in python_files(package)}
    assert folders <= listed, f"not in pyproject's packages: {sorted(folders - listed)}"


def test_a_module_of_cosim_over_300_lines_says_why():
    """The house rule of issue 28: a long module is split, or says at its top why not."""
    long = [f.relative_to(ROOT).as_posix() for f in python_files("cosim")
            if len(f.read_text(encoding="utf-8").splitlines()) > 300
            and "# Over 300 lines, for a reason:" not in f.read_text(encoding="utf-8")]
    assert not long, f"over 300 lines without a reason at the top: {long}"


def test_every_package_folder_has_its_init_and_git_ignores_none_of_our_files():
    """.gitignore's results/ (cosim run's default folder) once matched cosim/results/ too:
    git left out its new __init__.py, and the folder was a namespace package."""
    import shutil
    import subprocess
    files = [f for package in PACKAGES for f in python_files(package)]
    folders = {f.parent for f in files}
    assert not [d for d in folders if not (d / "__init__.py").is_file()], "no __init__.py"
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        return  # not a checkout (an unpacked sdist): nothing for git to ignore
    ignored = subprocess.run(["git", "check-ignore", "--no-index", *map(str, files)], cwd=ROOT,
                             capture_output=True, text=True).stdout.split()
    assert not ignored, f"ignored by .gitignore: {ignored}"


def test_every_name_cosim_exports_resolves():
    """``cosim.<name>`` for each of ``cosim.__all__``: the lazy table names a module and an
    attribute that exist (the move into sub-packages left ``load_scenario`` pointing at a
    module that does not define it, and only ``cosim.load_scenario`` noticed)."""
    import importlib

    import cosim
    for name in cosim.__all__:
        module, attr = cosim._EXPORTS[name]
        assert hasattr(importlib.import_module(f"cosim.{module}"), attr), name
        assert getattr(cosim, name) is getattr(importlib.import_module(f"cosim.{module}"),
                                               attr)
