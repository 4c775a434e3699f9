"""Every bench script's ``--help`` opens with its docstring's whole first paragraph."""

from __future__ import annotations

import ast
import runpy
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"
SCRIPTS = sorted(p for p in BENCH.glob("*.py")
                 if not p.name.startswith("_") and "argparse" in p.read_text())


def _words(text: str) -> str:
    return " ".join(text.split())


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_bench_help_gives_the_whole_first_paragraph(script, monkeypatch, capsys):
    doc = ast.get_docstring(ast.parse(script.read_text()))
    assert doc, f"{script.name} has no docstring"
    monkeypatch.syspath_prepend(str(BENCH))
    monkeypatch.setattr(sys, "argv", [str(script), "--help"])
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_path(str(script), run_name="__main__")
    assert exit_info.value.code == 0
    assert _words(doc.split("\n\n")[0]) in _words(capsys.readouterr().out)
