"""``pedloc demo``: simulate, evaluate with the paper's method (and the default), compare."""

from __future__ import annotations

from pathlib import Path

import pytest

from pedloc.cli import main
from pedloc.demo import demo_methods, run_demo
from pedloc.errors import ConfigError


def test_small_demo_writes_and_compares(tmp_path: Path) -> None:
    lines: list[str] = []
    result = run_demo(tmp_path / "demo", seed=3, n_success=6, n_failed=3, progress=False,
                      figures=False, echo=lines.append)
    text = "\n".join(lines)
    assert (tmp_path / "demo" / "dataset" / "trials.csv").is_file()
    for method in demo_methods():
        assert (tmp_path / "demo" / method / "summary.json").is_file()
        assert result.summaries[method]["n_trials"] == 9
    assert "Table I, ours (paper) vs the paper" in text
    assert "ours" in text
    assert "paper" in text
    assert "9.80" in text
    assert "3.07" in text
    if len(demo_methods()) > 1:
        assert "Methods compared" in text

    # a second run replaces the first
    run_demo(tmp_path / "demo", seed=4, n_success=6, n_failed=3, progress=False,
             figures=False, echo=lines.append)


def test_demo_refuses_a_foreign_dataset_folder(tmp_path: Path) -> None:
    (tmp_path / "demo" / "dataset").mkdir(parents=True)
    (tmp_path / "demo" / "dataset" / "data.csv").write_text("mine")
    with pytest.raises(ConfigError, match=r"not a pedloc output \(first: dataset/data.csv\)"):
        run_demo(tmp_path / "demo", n_success=2, n_failed=1, echo=lambda _: None)
    assert (tmp_path / "demo" / "dataset" / "data.csv").read_text() == "mine"


def test_demo_command(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                      monkeypatch: pytest.MonkeyPatch) -> None:
    import pedloc.demo

    calls: dict[str, object] = {}
    real = pedloc.demo.run_demo

    def small(out_dir, **kw):
        calls.update(kw, out_dir=out_dir)
        return real(out_dir, n_success=4, n_failed=2, figures=True, **kw)

    monkeypatch.setattr(pedloc.demo, "run_demo", small)
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--seed", "5", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert calls["out_dir"] == "pedloc-demo"
    assert calls["seed"] == 5
    assert "figures (paper): pedloc-demo/paper/" in out
    assert (tmp_path / "pedloc-demo" / "paper" / "optimization_path.png").is_file()


def test_demo_compares_two_methods_when_the_default_is_another(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import pedloc.demo
    from pedloc.solvers import METHODS

    others = sorted(set(METHODS) - {"paper"})
    assert others == ["fused"]
    monkeypatch.setattr(pedloc.demo, "DEFAULT_METHOD", others[0])
    lines: list[str] = []
    result = run_demo(tmp_path / "demo", n_success=4, n_failed=2, progress=False,
                      figures=False, echo=lines.append)
    assert list(result.summaries) == ["paper", others[0]]
    text = "\n".join(lines)
    assert "Methods compared on the same picks" in text
    assert (tmp_path / "demo" / others[0] / "estimates.csv").is_file()
