"""Co-simulation of the reservoir plant and the super-twisting controller FMUs.

    import cosim
    r = cosim.simulate("scenario-1")
    print(r.summary["events"])

:func:`simulate` (:mod:`cosim.simulation`) returns a :class:`Result`
(:mod:`cosim.result`); observers (:mod:`cosim.observers`) watch a run as it goes. The
names are imported on first use, so that ``cosim --help`` stays fast.
"""
from __future__ import annotations

_EXPORTS = {
    "simulate": ("simulation", "simulate"),
    "Result": ("result", "Result"),
    "Table": ("table", "Table"),
    "Observer": ("observers", "Observer"),
    "CsvObserver": ("observers", "CsvObserver"),
    "ProgressObserver": ("observers", "ProgressObserver"),
    "SpinUpCache": ("cache", "SpinUpCache"),
    "load_scenario": ("scenario", "load_scenario"),
}
__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'cosim' has no attribute {name!r}")
    import importlib
    module, attr = _EXPORTS[name]
    value = getattr(importlib.import_module(f"cosim.{module}"), attr)
    globals()[name] = value
    return value
