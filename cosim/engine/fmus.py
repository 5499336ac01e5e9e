"""Where the FMUs come from: build them when missing or stale, find them, check that they
carry the installed geometry.

``cosim build`` and :func:`cosim.simulate` both use :func:`locate_fmus`. An FMU is
rebuilt only when the fingerprint of its sources changes (:mod:`fmi_facade.build`).
The library's default folder is a per-user cache (:func:`default_fmu_dir`), so a script
that calls ``cosim.simulate()`` leaves nothing in its working folder; the command line
uses ``fmus/`` beside the user's results, as before.

FMUs for a geometry file other than the installed one (a scenario's ``geometry``) are
built and cached per geometry, in the subfolder ``geometry-<first 12 hex digits of its
sha256>`` of the FMU folder (:func:`geometry_dir`), named by their own model
identifier (``ReservoirPlant_<8 hex digits>``, :func:`model_identifier`). Each carries
the file's text in its script and in ``resources/geometry.toml``, and its digest as
every FMU does.

An FMU's identity (:func:`fmu_identity`) is what a checkpointed run records, what a resume
checks and what the spin-up cache keys on: the sources it was built from, its C layer's
among them, not its bytes, which also name the Python that built it.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from fmi_facade.build import fmu_fingerprint, fmu_geometry, is_current, sources_digest
from reservoir.geometry import DEFAULT_GEOMETRY
from reservoir.regions import output_regions

CLOSED_LOOP = ("ReservoirPlant", "SuperTwistingController")
ALL = CLOSED_LOOP + ("ScenarioSignals",)


def default_fmu_dir() -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "induced-seismicity-cosim" / "fmus"


def builders() -> dict:
    from controller_fmu.build import build_controller_fmu
    from plant_fmu.build import build_plant_fmu
    from signals_fmu.build import build_signals_fmu
    return {"ReservoirPlant": build_plant_fmu, "SuperTwistingController": build_controller_fmu,
            "ScenarioSignals": build_signals_fmu}


def packages() -> dict:
    """The source packages each FMU ships."""
    import controller_fmu.build as c
    import plant_fmu.build as p
    import signals_fmu.build as s
    return {"ReservoirPlant": p.PACKAGES, "SuperTwistingController": c.PACKAGES,
            "ScenarioSignals": s.PACKAGES}


def stale(fmu_dir: Path, names=ALL, geometry=None) -> list[str]:
    """The FMUs of ``names`` (for ``geometry``, in its folder ``fmu_dir``) that a build
    would (re)write: missing, or their sources changed since."""
    from fmi_facade.build import fingerprint
    shipped = packages()
    return [n for n in names
            if not is_current(Path(fmu_dir) / f"{model_identifier(n, geometry)}.fmu",
                              fingerprint(shipped[n], extra=_build_extra(n, geometry)))]


def _build_extra(name: str, geometry=None) -> str:
    """The ``extra`` of the FMU's build fingerprint (fmi_facade.build.build_if_stale)."""
    identifier = model_identifier(name, geometry)
    if identifier == name:
        return name
    return f"{identifier}:{output_regions(str(geometry)).digest}"


def source_identity(name: str, geometry=None) -> str:
    """The identity of FMU ``name`` for ``geometry`` as the installed sources build it:
    the build fingerprint without the interpreter, which only decides whether an FMU must
    be rebuilt where it runs, not what it computes."""
    return sources_digest(packages()[name], _build_extra(name, geometry))


def fmu_identities(paths, geometry=None) -> dict[str, str]:
    """:func:`fmu_identity` of the closed loop's FMUs at ``paths`` (plant, controller)."""
    return {n: fmu_identity(p, n, geometry) for n, p in zip(CLOSED_LOOP, paths)}


def fmu_identity(path: Path, name: str, geometry=None) -> str:
    """The identity of the FMU ``name`` at ``path``: :func:`source_identity` when it was
    built from the installed sources (it carries the fingerprint a build here would
    write), else ``build:<its fingerprint>``, which only that very build matches. A
    rebuild of the same sources in another environment has the same identity; the
    FMU's bytes would not (they name the interpreter that built it)."""
    from fmi_facade.build import fingerprint
    extra = _build_extra(name, geometry)
    if is_current(Path(path), fingerprint(packages()[name], extra=extra)):
        return sources_digest(packages()[name], extra)
    return f"build:{fmu_fingerprint(Path(path))}"


def model_identifier(name: str, geometry=None) -> str:
    """The model identifier of FMU ``name`` built for ``geometry``: the name itself for
    the installed geometry, ``NAME_<first 8 hex digits of the geometry's sha256>`` for
    another (FMUs in one process find their Python class by the identifier, so two
    geometries must not share it)."""
    if geometry is None:
        return name
    digest = output_regions(str(geometry)).digest
    return name if digest == output_regions().digest else f"{name}_{digest[:8]}"


def geometry_dir(fmu_dir: Path, geometry=None) -> Path:
    """Where the FMUs for ``geometry`` (a file; None: the installed one) live."""
    if geometry is None:
        return Path(fmu_dir)
    digest = output_regions(str(geometry)).digest
    if digest == output_regions().digest:
        return Path(fmu_dir)
    return Path(fmu_dir) / f"geometry-{digest[:12]}"


def build_fmus(fmu_dir: Path, force: bool = False, names=ALL, announce=None,
               geometry=None) -> list[Path]:
    """Build what is stale; ``announce(text)`` hears what is built and how long it took."""
    try:
        Path(fmu_dir).mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # one line, not pathlib's chain of each missing parent
        raise OSError(f"{fmu_dir}: cannot make the FMU folder ({exc.strerror or exc}); "
                      f"name a writable one (--fmus DIR, fmus=DIR) or set XDG_CACHE_HOME") \
            from None
    own, where = {}, ""
    if geometry is not None and geometry_dir(fmu_dir, geometry) != Path(fmu_dir):
        names = [n for n in names if n != "ScenarioSignals"]  # it knows no geometry
        fmu_dir = geometry_dir(fmu_dir, geometry)
        own, where = {"geometry": geometry}, f" for {Path(geometry).name}"
    todo = list(names) if force else stale(fmu_dir, names, own.get("geometry"))
    if todo and announce:
        files = ", ".join(f"{model_identifier(n, own.get('geometry'))}.fmu" for n in todo)
        announce(f"building {files}{where} in {fmu_dir} "
                 f"(once, and after the sources change) ...")
    wall = time.perf_counter()
    b = builders()
    paths = [b[n](fmu_dir, force=force, **own) for n in names]
    if todo and announce:
        announce(f"built in {time.perf_counter() - wall:.1f} s")
    return paths


def locate_fmus(fmu_dir: Path | None = None, build: bool = True, names=CLOSED_LOOP,
                announce=None, geometry=None):
    """The FMUs ``names`` in ``fmu_dir`` (default :func:`default_fmu_dir`), (re)built when
    stale unless ``build`` is False; each must carry the geometry this installation uses,
    or ``geometry`` (a file) when given: those are in :func:`geometry_dir`."""
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    if build:
        paths = tuple(build_fmus(fmu_dir, names=names, announce=announce, geometry=geometry))
    else:
        paths = tuple(geometry_dir(fmu_dir, geometry) / f"{model_identifier(n, geometry)}.fmu"
                      for n in names)
        for p in paths:
            if not p.is_file():
                raise FileNotFoundError(f"{p}: no such FMU (run 'cosim build --out "
                                        f"{fmu_dir}')")
    installed = output_regions(str(geometry) if geometry else DEFAULT_GEOMETRY).digest
    for p in paths:
        built_for = fmu_geometry(p)
        if built_for != installed:
            raise ValueError(f"{p}: built for geometry sha256 {str(built_for)[:12]}, not the "
                             f"installed {DEFAULT_GEOMETRY.name} (sha256 {installed[:12]}); "
                             f"rebuild it with 'cosim build --out {Path(p).parent}'")
    return paths
