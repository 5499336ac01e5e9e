"""``cosim``: build the FMUs, run scenarios through them, plot, list, validate, and study
mesh convergence.

One module per subcommand (``cosim/cli/run.py`` is ``cosim run``), each with its
``add_to(sub)`` for the parser and its ``cmd_*`` functions; :mod:`.common` holds what they
share. A subcommand's module imports its heavy parts inside its functions, so that
``cosim --help`` and a refused argument stay fast.

Exit codes: 0 on success; 1 for an error, printed as one line on stderr naming what was
wrong (``--debug`` shows the traceback instead); 2 for a command line that argparse
cannot parse (the Unix convention, with the usage text); 130 on Ctrl-C.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from ..messages import LEVELS, configure, log  # light: logging only
from .common import LOG_LEVEL_HELP

#: the subcommands, in the order of ``cosim --help``; each is the module of that name
COMMANDS = ("build", "run", "resume", "ssp", "optimise", "sweep", "plot", "list", "cache",
            "show", "info", "reference", "validate", "convergence", "study", "report",
            "retarget")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    p.add_argument("--log-level", choices=LEVELS, default="info", help=LOG_LEVEL_HELP)
    sub = p.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").add_to(sub)
    for command in sub.choices.values():  # also after the command: cosim run --log-level debug
        command.add_argument("--log-level", choices=LEVELS, default=argparse.SUPPRESS,
                             help=LOG_LEVEL_HELP)
    return p


def main(argv: list[str] | None = None, exiting: bool = False) -> int:
    """The command line; ``exiting``: the process ends when this returns (see entry)."""
    import signal

    from ..interrupt import install
    args = None
    guard = install()
    guard.ignore_after = exiting
    try:
        with guard:  # Ctrl-C and SIGTERM: see cosim.interrupt
            args = parser().parse_args(argv)
            configure(args.log_level)
            _warnings_as_messages()
            return args.func(args)
    except KeyboardInterrupt as exc:
        return _interrupted(guard, args, getattr(exc, "signum", signal.SIGINT))
    except BrokenPipeError:  # stdout closed by its reader (cosim cache | head): not an error
        import os  # to say, and the interpreter's last flush would fail on it too
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except Exception as exc:
        if guard.raised:
            # the signal's Interrupted, turned into another exception on its way out: a
            # C extension being imported (pybind11's "initialization failed") does that
            return _interrupted(guard, args, guard.pending)
        if args is not None and args.debug:
            raise
        _remove_made_folders()
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"cosim: error: {message}", file=sys.stderr)
        return 1


def _interrupted(guard, args, signum: int) -> int:
    """Ctrl-C or SIGTERM: the partial files and made folders removed, one line, 130/143."""
    import signal

    from ..interrupt import Interrupted
    # an explicit checkpoint keeps its partial results; nothing else stays half-written
    checkpointed = getattr(args, "command", None) == "resume" \
        or bool(getattr(args, "checkpoint_every", None))
    guard.remove_partials(keep_names=["results.csv.partial"] if checkpointed else ())
    _remove_made_folders()
    print(f"cosim: interrupted ({signal.Signals(signum).name})", file=sys.stderr)
    return Interrupted(signum).exit_code


def _warnings_as_messages() -> None:
    """Python warnings (a library's, numpy's) as our warning lines, under --log-level."""
    import warnings

    def show(message, category, filename, lineno, file=None, line=None):
        log.warning(str(message))
    warnings.showwarning = show


def _remove_made_folders() -> None:
    from ..engine.output_lock import remove_made_folders
    remove_made_folders()


def entry() -> None:
    """The ``cosim`` command. Once main has returned, every file is complete and the
    summary printed: a Ctrl-C during the interpreter's shutdown then changes nothing, and
    the exit status stays main's (it was -2, killed by SIGINT, when one came there).

    The interpreter's own shutdown then only tears down its modules and frees memory:
    0.08-0.1 s after a run here (the whole tail after the figures), for nothing the
    command leaves behind. So, when no other thread runs, the exit handlers run, the
    streams are flushed and the process ends with ``os._exit``, as a multiprocessing
    child does; otherwise (a thread still running) the ordinary exit, which joins it."""
    code = main(exiting=True)
    import threading
    if threading.active_count() > 1:
        sys.exit(code)
    import atexit
    import os
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a reader gone, or a stream closed: nothing to save
            pass
    os._exit(code)
