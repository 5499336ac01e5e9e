"""Co-simulation of the reservoir plant and the super-twisting controller FMUs.

    import cosim
    r = cosim.simulate("scenario-1")
    print(r.summary["events"])

:func:`simulate` (:mod:`cosim.engine.simulation`) returns a :class:`Result`
(:mod:`cosim.results.result`); observers (:mod:`cosim.results.observers`) watch a run as it
goes. The names are imported on first use, so that ``cosim --help`` stays fast.

The parts, one sub-package each: :mod:`cosim.engine` (the master, the FMUs and the runs),
:mod:`cosim.scenarios` (what to run), :mod:`cosim.results` (what a run gives and its
figures), :mod:`cosim.studies` (sweeps, trade-off studies, convergence, the report),
:mod:`cosim.optimal` (the seismicity-optimal operation's numerics) and :mod:`cosim.cli`
(one module per subcommand). :mod:`cosim.files`, :mod:`cosim.forked`,
:mod:`cosim.interrupt`, :mod:`cosim.messages` and :mod:`cosim.write_errors` are the small
pieces every part uses: safe writes, forked workers, Ctrl-C, our messages.
"""
from __future__ import annotations

_EXPORTS = {
    "simulate": ("engine.simulation", "simulate"),
    "Result": ("results.result", "Result"),
    "Table": ("results.table", "Table"),
    "Observer": ("results.observers", "Observer"),
    "CsvObserver": ("results.observers", "CsvObserver"),
    "ProgressObserver": ("results.observers", "ProgressObserver"),
    "SpinUpCache": ("engine.cache", "SpinUpCache"),
    "load_scenario": ("scenarios.reader", "load_scenario"),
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
