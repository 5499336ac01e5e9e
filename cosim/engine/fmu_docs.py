"""The variable tables in the FMU readmes, generated from the tables the FMUs are built
from (:func:`fmi_facade.docs.variable_table_markdown`).

    python -m cosim.engine.fmu_docs            # check: exit 1 when a table is out of date
    python -m cosim.engine.fmu_docs --update   # rewrite the blocks in place

The readmes are found beside the packages of a source checkout (or an installation);
the command is a developer tool, and lives here because it knows all three FMUs.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from fmi_facade.docs import BEGIN, END, variable_table_markdown
from fmi_facade.variables import VariableTable

ROOT = Path(__file__).resolve().parents[2]


def readme_tables() -> dict[Path, Callable[[], VariableTable]]:
    """Each FMU readme and the table it documents (imported when asked for)."""
    def plant():
        from plant_fmu.fmu import ReservoirPlant
        return ReservoirPlant.TABLE

    def controller():
        from controller_fmu.table import controller_table
        return controller_table()

    def signals():
        from signals_fmu.fmu import ScenarioSignals
        return ScenarioSignals.TABLE

    return {ROOT / "plant_fmu" / "readme.md": plant,
            ROOT / "controller_fmu" / "readme.md": controller,
            ROOT / "signals_fmu" / "readme.md": signals}


def block(text: str, path: Path | str = "readme") -> str:
    """The text between the markers (exclusive) of a readme."""
    try:
        start = text.index(BEGIN) + len(BEGIN)
        end = text.index(END, start)
    except ValueError:
        raise ValueError(f"{path}: no {BEGIN} ... {END} block") from None
    return text[start:end]


def with_block(text: str, table: VariableTable, path: Path | str = "readme") -> str:
    """``text`` with its block replaced by the generated table."""
    old = block(text, path)
    start = text.index(BEGIN) + len(BEGIN)
    return text[:start] + "\n" + variable_table_markdown(table) + text[start + len(old):]


def stale_readmes() -> list[Path]:
    """The readmes whose block differs from the generated table."""
    return [path for path, table in readme_tables().items()
            if block(path.read_text(encoding="utf-8"), path).strip("\n")
            != variable_table_markdown(table()).strip("\n")]


def update_readmes() -> list[Path]:
    """Rewrite every block that is out of date; returns the files written."""
    written = []
    for path, table in readme_tables().items():
        text = path.read_text(encoding="utf-8")
        new = with_block(text, table(), path)
        if new != text:
            path.write_text(new, encoding="utf-8")
            written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cosim.engine.fmu_docs",
                                description="Check (or with --update rewrite) the variable "
                                            "tables in the FMU readmes.")
    p.add_argument("--update", action="store_true", help="rewrite the tables in place")
    args = p.parse_args(argv)
    if args.update:
        for path in update_readmes():
            print(f"updated {path.relative_to(ROOT)}")
        return 0
    stale = stale_readmes()
    for path in stale:
        print(f"{path.relative_to(ROOT)}: variable table out of date "
              f"(run 'python -m cosim.engine.fmu_docs --update')", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
