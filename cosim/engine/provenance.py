"""What a run's summary records of how it was made (summary.json, ``Result.summary``)."""
from __future__ import annotations

from ..scenarios.scenario import Scenario


def provenance(s: Scenario) -> dict:
    """What a summary records of how the run was made: the FMU parameters set outside
    the scenario's file (``--set``, ``set=``) with their values, every parameter the
    scenario gives the FMUs, and the versions of the packages that computed it."""
    import fmpy
    import numpy
    import scipy
    versions = {"numpy": numpy.__version__, "scipy": scipy.__version__,
                "fmpy": fmpy.__version__}
    # the installed distributions' metadata (6 ms each here): pythonfmu is not imported
    # by a run, scikit-fem only where a mesh is assembled (reservoir.fem), and this
    # package has no __version__ of its own
    from importlib.metadata import PackageNotFoundError, version
    for package in ("scikit-fem", "induced-seismicity-cosim", "pythonfmu"):
        try:
            versions[package] = version(package)
        except PackageNotFoundError:
            versions[package] = None
    overrides = {key: getattr(s, key.partition(".")[0]).get(key.partition(".")[2])
                 for key, _ in s.overridden}
    return {"overrides": overrides, "plant_parameters": dict(s.plant),
            "controller_parameters": dict(s.controller), "versions": versions}
