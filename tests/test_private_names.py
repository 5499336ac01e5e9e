"""The FMU's code under its private package name: every absolute import of a shipped
package is rewritten, binds the same names, and nothing else changes."""
from __future__ import annotations

import sys
import textwrap

import pytest

from fmi_facade.private_names import private_name, rewrite_imports

SOURCE = textwrap.dedent('''\
    """doc: import a (not code)"""
    import a
    import a.b
    import a.b as c, os
    from a.b import f as g, h
    from a import (
        b,
    )
    from . import sibling
    from other import x
    import otherpkg.a
    def late():
        import a.b; from a.b import f
        return a.b.f, f
    text = "from a import b"  # é
    ''')


def test_imports_are_rewritten_and_bind_the_same_names(tmp_path, monkeypatch):
    out = rewrite_imports(SOURCE, {"a"}, "_p")
    assert out.count("\n") == SOURCE.count("\n")  # line numbers stay
    assert '"""doc: import a (not code)"""' in out and 'text = "from a import b"  # é' in out
    assert "from . import sibling" in out and "from other import x" in out
    assert "import otherpkg.a" in out
    # run it against a package "a" that exists only as _p.a
    root = tmp_path / "_p" / "a"
    (root / "b").mkdir(parents=True)
    (tmp_path / "_p" / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "b" / "__init__.py").write_text("def f(): return 1\nh = 2\n")
    (tmp_path / "other.py").write_text("x = 3\n")
    (tmp_path / "otherpkg" / "a").mkdir(parents=True)
    (tmp_path / "otherpkg" / "__init__.py").write_text("")
    (tmp_path / "otherpkg" / "a" / "__init__.py").write_text("")
    (tmp_path / "mod" ).mkdir()
    (tmp_path / "mod" / "__init__.py").write_text(out)
    (tmp_path / "mod" / "sibling.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path))
    import mod
    try:
        assert mod.a.__name__ == "_p.a" and mod.c.__name__ == "_p.a.b"
        assert mod.g() == 1 and mod.h == 2 and mod.b.__name__ == "_p.a.b"
        assert mod.late()[0] is mod.g
        assert "a" not in sys.modules  # the public name was never imported
    finally:
        for name in [n for n in sys.modules if n.split(".")[0] in ("mod", "_p", "other",
                                                                    "otherpkg")]:
            del sys.modules[name]


def test_untouched_without_imports_of_the_packages():
    assert rewrite_imports(SOURCE, {"zzz"}, "_p") == SOURCE


@pytest.mark.parametrize("identifier", ["ReservoirPlant", "ReservoirPlant_ab12-cd"])
def test_the_private_name_is_an_identifier(identifier):
    name = private_name(identifier, "0123456789abcdef")
    assert name.isidentifier() and name.endswith("0123456789ab")
