"""The FMU readmes: their variable tables equal the generated ones (fmi_facade.docs), the
generator hides no variable, and the readmes cite the paper by title."""
from __future__ import annotations

import re
from itertools import product

import pytest

from cosim.engine import fmu_docs
from fmi_facade import docs
from fmi_facade.build import source_files
from fmi_facade.variables import Var, VariableTable, vector

READMES = fmu_docs.readme_tables()
UPDATE = "python -m cosim.engine.fmu_docs --update"
TITLE = ("Control of Human-Induced Seismicity in Underground Reservoirs Governed by a "
         "Nonlinear 3D PDE-ODE System")


def _id(path):
    return path.parent.name


@pytest.mark.parametrize("path", READMES, ids=_id)
def test_readme_table_is_the_generated_one(path):
    text = path.read_text(encoding="utf-8")
    want = docs.variable_table_markdown(READMES[path]())
    assert fmu_docs.block(text, path).strip("\n") == want.strip("\n"), \
        f"{path.parent.name}/readme.md: the variable table is out of date; run '{UPDATE}'"


def _expand(name: str) -> list[str]:
    """``x[1,1]..x[2,3]`` back to its scalar names (row-major)."""
    if ".." not in name:
        return [name]
    first, last = name.split("..")
    base, lo = first[:-1].split("[")
    _, hi = last[:-1].split("[")
    lo, hi = [int(i) for i in lo.split(",")], [int(i) for i in hi.split(",")]
    assert lo == [1] * len(lo), name
    return [f"{base}[{','.join(map(str, i))}]"
            for i in product(*(range(1, n + 1) for n in hi))]


def _names(markdown: str) -> list[str]:
    return [n for line in markdown.splitlines()[2:]
            for n in _expand(re.match(r"\| `([^`]+)` \|", line)[1])]


@pytest.mark.parametrize("path", READMES, ids=_id)
def test_table_lists_every_variable_once_in_value_reference_order(path):
    table = READMES[path]()
    md = docs.variable_table_markdown(table)
    assert _names(md) == [v.name for v in table.rows]
    assert all(line.count(" | ") == len(docs.COLUMNS) - 1 for line in md.splitlines())


def test_controller_runs_are_collapsed():
    md = docs.variable_table_markdown(READMES[fmu_docs.ROOT / "controller_fmu" / "readme.md"]())
    rows = {re.match(r"\| `([^`]+)` \|", line)[1]: line for line in md.splitlines()[2:]}
    assert {"Q[1]..Q[29]", "W[1,1]..W[2,29]", "B0_incidence[1,1]..B0_incidence[6,29]",
            "sigma[1]..sigma[6]"} <= set(rows)
    assert len(rows) < 40  # not the 315 scalars
    assert "participation of well W01…W29 in demand row 1…2" in rows["W[1,1]..W[2,29]"]
    assert "{Ten Boer, Appingedam, Slochteren, Hoogezand-Sappemeer, Veendam, Complement}" \
        in rows["sigma[1]..sigma[6]"]
    assert "| 0 or 1 |" in rows["B0_incidence[1,1]..B0_incidence[6,29]"]


def test_runs_with_a_gap_or_a_differing_attribute_stay_expanded():
    par = {"causality": "parameter", "variability": "fixed", "unit": "1"}
    rows = [Var("a[1]", description="x", start=1.0, **par),
            Var("a[3]", description="x", start=1.0, **par),  # gap: a[2] missing
            *vector("b", 3, description="b {i}", start=[0.0, 1.0, 2.0], **par),
            Var("c[1]", description="c", start=0.0, **par),
            Var("c[2]", description="c", start=0.0, min=0.0, **par),  # differs in min
            Var("d", description="has | a pipe and R*", start=2.0, **par)]
    md = docs.variable_table_markdown(VariableTable(rows))
    names = [re.match(r"\| `([^`]+)` \|", line)[1] for line in md.splitlines()[2:]]
    assert names == ["a[1]", "a[3]", "b[1]..b[3]", "c[1]", "c[2]", "d"]
    assert "| 0 to 2 |" in md and "b 1…3" in md
    assert r"has \| a pipe and R\*" in md


def test_update_rewrites_only_the_block(tmp_path):
    table = VariableTable([Var("x", "parameter", "fixed", "m", "a length", start=1.0)])
    text = f"# title\n\nprose\n\n{docs.BEGIN}\nstale\n{docs.END}\n\nafter\n"
    new = fmu_docs.with_block(text, table)
    assert new.startswith("# title\n\nprose\n\n" + docs.BEGIN + "\n| name |")
    assert new.endswith(docs.END + "\n\nafter\n") and "stale" not in new
    assert fmu_docs.with_block(new, table) == new
    with pytest.raises(ValueError, match="no <!-- variables:begin -->"):
        fmu_docs.block("no markers")


@pytest.mark.parametrize("path", READMES, ids=_id)
def test_readme_cites_the_paper_by_title_not_by_path(path):
    text = " ".join(path.read_text(encoding="utf-8").split())
    assert TITLE in text and "Gutiérrez-Oribio & Stefanou" in text
    assert ".tex" not in text and "shared/paper" not in text


@pytest.mark.parametrize("folder", ["plant_fmu", "controller_fmu"])
def test_readme_says_how_the_reference_is_regenerated(folder):
    text = (fmu_docs.ROOT / folder / "readme.md").read_text(encoding="utf-8")
    assert "python -m cosim.studies.reference --update" in text and "regression guard" in text
    assert "fmi_facade/native/cosim_fmi2.c" in text and "simulate_fmu" in text


def test_readmes_do_not_enter_the_fmu_fingerprint():
    """An edit of a readme must not make built FMUs stale (fmi_facade.build hashes only
    .py/.toml/.csv/.c). pythonfmu still copies the whole package folder, so the readme
    travels inside the FMU's resources/, where nothing reads it."""
    hashed = {f.name for f in source_files([p.parent for p in READMES])}
    assert "readme.md" not in hashed
