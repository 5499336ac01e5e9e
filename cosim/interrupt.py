"""Ctrl-C and SIGTERM for the command line: one line, exit 130 or 143, every FMU instance
terminated and freed, no partial file left, and never an exception inside an FMI call.

Python delivers a signal to the main thread between two bytecodes, wherever they are. In
our FMUs that may be the slave's own Python code, which pythonfmu is running inside an
FMI call: an exception there goes through pythonfmu's C++ exception path, which releases
objects it still uses (seen: "Fatal py exception ... KeyboardInterrupt()", then segfaults
in fmi2Terminate during clean-up). So the handler looks at the Python stack it
interrupts: if it is inside an FMI call or inside the handling of an instance, it only
notes the signal and checks again every 20 ms (``ITIMER_REAL``), until the stack has left
those frames; then it raises :class:`Interrupted` (a ``KeyboardInterrupt``), which the
``with`` blocks that own the instances unwind in order. Later signals are noted and
ignored, so the clean-up itself is never cut short.

Every FMI call the toolkit makes goes through :mod:`cosim.engine.fmu_instance`, and the code an
FMU runs is called from there: Python links the frames of a call made back into it from
C (pythonfmu's) to the frame that made the C call. So a frame of that module, or of
:mod:`cosim.engine.compat`, on the stack is what "inside" means (and, should the link ever be
missing, a frame of code loaded from an FMU's resources folder). The FMU packages'
frames alone are not: the master runs them too, outside any FMI call, for the W search
(up to 9.5 s, which a Ctrl-C had to wait out), the B0 matrix or a build.

Around ``os.fork`` (:func:`held`) signals are only noted in the same way.

Every file opened for writing whose name contains ``.partial`` is noted (an audit hook on
``open``); :meth:`Guard.remove_partials` deletes those still there, except the ones the
caller keeps (an explicit checkpoint's ``results.csv.partial``).

The handlers are installed by ``cosim.cli.main``, the entry point, as its first step.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
from contextlib import contextmanager
from pathlib import Path

EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
#: the files whose frames are inside an FMI call (every call goes through them) or inside
#: our own instance bookkeeping, so that an instance is never half created or half freed
_OWN_FILES = {("cosim", "engine", "fmu_instance.py"), ("cosim", "engine", "compat.py")}
RECHECK_S = 0.02


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM, raised outside every FMI call; ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return EXIT_CODES.get(self.signum, 128 + self.signum)


def _unsafe(frame) -> bool:
    """Whether the stack at ``frame`` is inside an FMI call or our instance handling."""
    while frame is not None:
        path = frame.f_code.co_filename
        parts = Path(path).parts
        if parts[-3:] in _OWN_FILES:
            return True
        if _in_fmu_resources(path):
            return True
        frame = frame.f_back
    return False


_RESOURCES: dict[str, bool] = {}


def _in_fmu_resources(path: str) -> bool:
    """Whether ``path`` is code from an extracted FMU's resources folder: it runs only
    inside FMI calls (the master imports the installed packages)."""
    known = _RESOURCES.get(path)
    if known is None:
        parts = Path(path).parts
        known = any(part == "resources" and os.path.isfile(
            os.path.join(*parts[:i], "modelDescription.xml"))
            for i, part in enumerate(parts) if i)
        _RESOURCES[path] = known
    return known


class Guard:
    """The installed handlers; :func:`install` makes the one guard of the process."""

    def __init__(self):
        self.pending: int | None = None
        self.raised = False
        self.active = False
        self.partials: set[str] = set()
        self._previous: dict[int, object] = {}
        #: leave SIGINT and SIGTERM ignored on exit (the process ends next: cosim.cli.entry)
        self.ignore_after = False

    def __enter__(self) -> "Guard":
        self.pending, self.raised, self.active = None, False, True
        self.partials.clear()
        if threading.current_thread() is threading.main_thread():
            for signum, handler in ((signal.SIGINT, self._handler),
                                    (signal.SIGTERM, self._handler),
                                    (signal.SIGALRM, self._recheck)):
                self._previous[signum] = signal.signal(signum, handler)
        return self

    def __exit__(self, *exc) -> None:
        """Put the previous handlers back (main() may run inside another program)."""
        self.active = False
        if self._previous:
            signal.setitimer(signal.ITIMER_REAL, 0)
            for signum, handler in self._previous.items():
                # after an interruption the process only reports and exits: a second
                # Ctrl-C must not cut that short
                ignore = (self.raised or self.ignore_after) and signum != signal.SIGALRM
                signal.signal(signum, signal.SIG_IGN if ignore else handler)
            self._previous.clear()

    def _handler(self, signum, frame):
        if self.raised:
            return  # already unwinding: let the clean-up finish
        if self.pending is None:
            self.pending = signum
        self._deliver(frame)

    def _recheck(self, signum, frame):
        if self.pending is not None and not self.raised:
            self._deliver(frame)

    def _deliver(self, frame):
        if _held or _unsafe(frame):
            signal.setitimer(signal.ITIMER_REAL, RECHECK_S)
            return
        signal.setitimer(signal.ITIMER_REAL, 0)
        self.raised = True
        raise Interrupted(self.pending)

    def _audit(self, event, args):
        if self.active and event == "open" and args and isinstance(args[0], (str, bytes, os.PathLike)):
            mode = args[1] if len(args) > 1 else None
            flags = args[2] if len(args) > 2 else 0
            writes = (isinstance(mode, str) and any(c in mode for c in "wax+")) or (
                isinstance(flags, int) and flags & (os.O_WRONLY | os.O_RDWR))
            name = os.fsdecode(args[0])
            if writes and ".partial" in os.path.basename(name):
                self.partials.add(os.path.abspath(name))

    def remove_partials(self, keep_names=()) -> list[str]:
        """Delete the partial files this process wrote and left, but those named (base
        name) in ``keep_names``."""
        removed = []
        for name in sorted(p for p in self.partials if os.path.basename(p) not in keep_names):
            try:
                os.unlink(name)
                removed.append(name)
            except FileNotFoundError:
                pass
            except OSError:
                pass  # not ours to fight over; the line on stderr still says interrupted
        return removed


_GUARD: Guard | None = None
_held = 0


@contextmanager
def held():
    """Signals noted but not raised inside (delivered 20 ms after it ends): around
    ``os.fork``, whose at-fork callbacks swallow an exception and whose child must never
    run the parent's clean-up (:mod:`cosim.forked`)."""
    global _held
    _held += 1
    try:
        yield
    finally:
        _held -= 1


def install() -> Guard:
    """The guard of the process, to use as ``with install() as guard:``: inside, SIGINT and
    SIGTERM are handled as described above (in the main thread)."""
    global _GUARD
    if _GUARD is None:
        _GUARD = Guard()
        sys.addaudithook(lambda event, args: _GUARD._audit(event, args))
    return _GUARD
