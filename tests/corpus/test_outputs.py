"""Bad-output corpus: what pedloc does to folders and files it is asked to write.

Every case asserts the one-line message (or the exit code of a clean run), and that the
user's files survive byte for byte: a folder of user files (thesis.tex, src/code.py,
.git/) is never deleted, an earlier output is replaced only when its manifest proves
pedloc wrote all of it, and an interrupted run (Ctrl-C or SIGTERM, in-process and in a
real subprocess) leaves no hidden ``.NAME.tmp-*``/``.NAME.old-*`` siblings.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

import pedloc
from pedloc.cli import main
from pedloc.config import read_config
from pedloc.errors import ConfigError
from pedloc.io.atomic import MANIFEST_NAME, check_output_folder
from pedloc.provenance import config_sha256

from ..conftest import write_noiseless_dataset

#: The folder that holds the pedloc package these tests import (for the subprocesses).
SRC = Path(pedloc.__file__).resolve().parent.parent

TRIALS = [("p0", (0.3, -1.2, 0.4), (0.2, 0.0, 1.0), "success"),
          ("p1", (0.2, -0.3, 1.0), (0.1, 0.3, 1.0), "failed")]


# --- helpers -----------------------------------------------------------------------

def user_folder(path: Path) -> Path:
    """A folder of a user's own work."""
    (path / "src").mkdir(parents=True, exist_ok=True)
    (path / ".git" / "refs").mkdir(parents=True, exist_ok=True)
    (path / "thesis.tex").write_text("\\chapter{Peduncles}\n")
    (path / "src" / "code.py").write_text("print('mine')\n")
    (path / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    (path / ".git" / "refs" / "main").write_text("0" * 40 + "\n")
    return path


def snapshot(path: Path) -> dict[str, bytes]:
    """Every file under `path` (relative name → bytes)."""
    return {p.relative_to(path).as_posix(): p.read_bytes()
            for p in sorted(path.rglob("*")) if p.is_file()}


def leftovers(parent: Path) -> list[str]:
    """Hidden siblings pedloc writes through (``.NAME.tmp-*``, ``.NAME.old-*``...)."""
    return sorted(p.name for p in parent.iterdir()
                  if p.name.startswith(".") and any(f".{t}-" in p.name
                                                    for t in ("tmp", "old", "probe")))


def one_error(capsys: pytest.CaptureFixture[str]) -> str:
    """The single line pedloc printed on stderr (no traceback)."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("pedloc: error: ")
    assert "Traceback" not in err[0]
    return err[0]


def evaluate(ds: Path, out: Path | str, *extra: str) -> int:
    return main(["evaluate", str(ds), "--out", str(out), "--method", "paper", "--no-figures",
                 "--no-progress", *extra])


@pytest.fixture(scope="module")
def module_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("corpus_outputs")


@pytest.fixture(scope="module")
def _dataset(module_dir: Path) -> Path:
    return write_noiseless_dataset(module_dir / "ds", TRIALS)


@pytest.fixture(scope="module")
def _earlier(module_dir: Path, _dataset: Path) -> Path:
    """An earlier ``pedloc evaluate`` output (with its manifest)."""
    out = module_dir / "earlier"
    assert evaluate(_dataset, out) == 0
    return out


@pytest.fixture
def ds(tmp_path: Path, _dataset: Path) -> Path:
    return Path(shutil.copytree(_dataset, tmp_path / "ds"))


@pytest.fixture
def earlier(tmp_path: Path, _earlier: Path, capsys: pytest.CaptureFixture[str]) -> Path:
    capsys.readouterr()
    return Path(shutil.copytree(_earlier, tmp_path / "results"))


# --- 1. data loss: evaluate --out ----------------------------------------------------

@pytest.mark.parametrize(("marker", "message"), [
    ("estimates.csv", r"holds estimates\.csv but no \.pedloc-manifest\.json"),
    ("summary.json", r"holds summary\.json but no \.pedloc-manifest\.json"),
])
def test_user_folder_with_an_output_marker_is_refused(capsys, ds, tmp_path, marker, message):
    out = user_folder(tmp_path / "work")
    (out / marker).write_text("mine, not pedloc's\n")
    before = snapshot(out)
    assert evaluate(ds, out) == 2
    line = one_error(capsys)
    assert str(out) in line
    assert re.search(message, line)
    with pytest.raises(ConfigError, match=message):
        check_output_folder(out)
    assert "older pedloc" in line
    assert "first file: .git/HEAD" in line
    assert "choose another --out" in line
    assert snapshot(out) == before
    assert leftovers(tmp_path) == []


def test_user_folder_without_markers_is_refused_naming_the_first_file(capsys, ds, tmp_path):
    out = user_folder(tmp_path / "work")
    before = snapshot(out)
    assert evaluate(ds, out) == 2
    line = one_error(capsys)
    assert line.endswith(f"--out {out}: is not empty and is not a pedloc output "
                         "(first: .git/HEAD); refusing to replace it")
    assert snapshot(out) == before


@pytest.mark.parametrize(("add", "first"), [
    (lambda d: (d / "stray.txt").write_text("x"), "stray.txt"),
    (lambda d: user_folder(d), ".git/"),
    (lambda d: (d / "thesis.tex").write_text("mine"), "thesis.tex"),
    (lambda d: (d / "notes").mkdir(), "notes/"),
    (lambda d: (d / "figs").mkdir() or (d / "figs" / "plot.png").write_bytes(b"\x89PNG"),
     "figs/"),
    (lambda d: (d / "link").symlink_to(d / "estimates.csv"), "link"),
])
def test_earlier_output_with_a_stray_entry_is_refused(capsys, ds, earlier, add, first):
    add(earlier)
    before = snapshot(earlier)
    assert evaluate(ds, earlier) == 2
    line = one_error(capsys)
    assert f"--out {earlier}: holds {first}" in line
    assert "which pedloc did not write; refusing to replace it" in line
    assert snapshot(earlier) == before
    assert leftovers(earlier.parent) == []


def test_earlier_output_with_a_changed_file_is_refused(capsys, ds, earlier):
    with (earlier / "estimates.csv").open("a") as fh:
        fh.write("my own row\n")
    before = snapshot(earlier)
    assert evaluate(ds, earlier) == 2
    assert "holds estimates.csv (changed since pedloc wrote it)" in one_error(capsys)
    assert snapshot(earlier) == before


def test_manifest_listing_a_user_file_with_another_hash_is_refused(capsys, ds, earlier):
    manifest = json.loads((earlier / MANIFEST_NAME).read_text())
    manifest["files"]["thesis.tex"] = {"size": 4, "sha256": "0" * 64}
    (earlier / MANIFEST_NAME).write_text(json.dumps(manifest))
    (earlier / "thesis.tex").write_text("mine")
    assert evaluate(ds, earlier) == 2
    assert "holds thesis.tex (changed since pedloc wrote it)" in one_error(capsys)
    assert (earlier / "thesis.tex").read_text() == "mine"


@pytest.mark.parametrize("text", ["{not json", "[]", '{"files": {}}',
                                  '{"written_by": "pedloc", "files": []}'])
def test_unreadable_manifest_is_refused(capsys, ds, earlier, text):
    (earlier / MANIFEST_NAME).write_text(text)
    before = snapshot(earlier)
    assert evaluate(ds, earlier) == 2
    assert (f"--out {earlier}: .pedloc-manifest.json is unreadable, so pedloc cannot prove "
            "it wrote this folder") in one_error(capsys)
    assert snapshot(earlier) == before


def test_earlier_output_is_replaced_with_a_fresh_manifest(capsys, ds, earlier):
    assert evaluate(ds, earlier) == 0
    assert capsys.readouterr().err == ""
    manifest = json.loads((earlier / MANIFEST_NAME).read_text())
    assert manifest["written_by"] == "pedloc"
    assert sorted(manifest["files"]) == ["estimates.csv", "summary.json"]
    assert sorted(snapshot(earlier)) == [MANIFEST_NAME, "estimates.csv", "summary.json"]
    assert leftovers(earlier.parent) == []


def test_earlier_output_missing_a_listed_file_is_replaced(capsys, ds, earlier):
    (earlier / "summary.json").unlink()
    assert evaluate(ds, earlier) == 0
    assert (earlier / "summary.json").is_file()


def test_empty_folder_is_used(capsys, ds, tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert evaluate(ds, out) == 0
    assert (out / "estimates.csv").is_file()
    assert (out / MANIFEST_NAME).is_file()


def test_out_is_a_file(capsys, ds, tmp_path):
    out = tmp_path / "results.csv"
    out.write_text("mine\n")
    assert evaluate(ds, out) == 2
    assert one_error(capsys).endswith("exists and is not a folder; refusing to replace it")
    assert out.read_text() == "mine\n"


def test_out_is_a_symbolic_link(capsys, ds, tmp_path):
    target = user_folder(tmp_path / "work")
    before = snapshot(target)
    link = tmp_path / "link"
    link.symlink_to(target)
    assert evaluate(ds, link) == 2
    assert "is a symbolic link; name the folder itself" in one_error(capsys)
    assert snapshot(target) == before
    assert link.is_symlink()


def test_out_dot_in_a_user_folder(capsys, ds, tmp_path, monkeypatch):
    work = user_folder(tmp_path / "work")
    before = snapshot(work)
    monkeypatch.chdir(work)
    assert evaluate(ds, ".") == 2
    assert "--out .: is the working folder or holds it" in one_error(capsys)
    assert snapshot(work) == before


def test_out_dot_in_an_earlier_output(capsys, ds, earlier, monkeypatch):
    monkeypatch.chdir(earlier)
    before = snapshot(earlier)
    assert evaluate(ds, ".") == 2
    assert "is the working folder or holds it" in one_error(capsys)
    assert snapshot(earlier) == before


def test_out_an_ancestor_of_the_working_folder(capsys, ds, tmp_path, monkeypatch):
    work = user_folder(tmp_path / "work")
    monkeypatch.chdir(work / "src")
    before = snapshot(work)
    assert evaluate(ds, "..") == 2
    assert "--out ..: is the working folder or holds it" in one_error(capsys)
    assert snapshot(work) == before


def test_out_is_the_dataset(capsys, ds):
    before = snapshot(ds)
    assert evaluate(ds, ds) == 2
    assert f"would replace {ds.resolve()}, which it contains" in one_error(capsys)
    assert snapshot(ds) == before


def test_out_holds_the_dataset(capsys, ds):
    before = snapshot(ds)
    assert evaluate(ds, ds.parent) == 2
    assert f"would replace {ds.resolve()}, which it contains" in one_error(capsys)
    assert snapshot(ds) == before


def test_out_inside_the_dataset(capsys, ds):
    before = snapshot(ds)
    assert evaluate(ds, ds / "results") == 2
    assert f"lies inside {ds.resolve()}; write the output elsewhere" in one_error(capsys)
    assert snapshot(ds) == before
    assert not (ds / "results").exists()


def test_out_under_a_file_is_refused_before_fitting(capsys, ds, tmp_path, monkeypatch):
    import pedloc.evaluate.cli as evaluate_cli

    def never(*args, **kwargs):
        raise AssertionError("fitted before checking --out")

    monkeypatch.setattr(evaluate_cli, "evaluate_dataset", never)
    (tmp_path / "plain").write_text("mine")
    assert evaluate(ds, tmp_path / "plain" / "results") == 2
    assert f"cannot write there: {tmp_path / 'plain'} is not a folder" in one_error(capsys)
    assert (tmp_path / "plain").read_text() == "mine"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_under_a_read_only_folder_is_refused_before_fitting(capsys, ds, tmp_path,
                                                                monkeypatch):
    import pedloc.evaluate.cli as evaluate_cli

    monkeypatch.setattr(evaluate_cli, "evaluate_dataset", None)  # calling it would fail
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert evaluate(ds, ro / "results") == 2
        assert f"cannot write in {ro}: Permission denied" in one_error(capsys)
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


def test_api_write_evaluation_refuses_a_user_folder(ds, tmp_path):
    from pedloc.evaluate import evaluate_dataset, write_evaluation

    ev = evaluate_dataset(ds, method="paper", progress=False)
    out = user_folder(tmp_path / "work")
    before = snapshot(out)
    with pytest.raises(ConfigError, match=r"is not a pedloc output \(first: \.git/HEAD\)"):
        write_evaluation(ev, out, figures=False)
    assert snapshot(out) == before
    assert leftovers(tmp_path) == []


# --- 1. data loss: demo --out --------------------------------------------------------

@pytest.fixture
def fast_simulator(monkeypatch, _dataset):
    """Demo runs with the tiny noiseless dataset in place of a simulation, and a stand-in
    figure (the folder handling is under test, not the figures)."""
    import pedloc.plots
    import pedloc.simulate

    def copy(out_dir, **kwargs):
        shutil.copytree(_dataset, out_dir)
        (Path(out_dir) / "simulation.toml").write_text("# stand-in\n")

    def figure(evaluation, out_dir, **_):
        (Path(out_dir) / "figure.png").write_bytes(b"\x89PNG stand-in")
        return {"figure.png": "stand-in"}, None

    monkeypatch.setattr(pedloc.simulate, "simulate_dataset", copy)
    monkeypatch.setattr(pedloc.plots, "write_figures", figure)


def demo(out: Path) -> int:
    return main(["demo", "--out", str(out), "--no-progress"])


def test_demo_out_an_existing_file(capsys, tmp_path, fast_simulator):
    out = tmp_path / "demo"
    out.write_text("mine")
    assert demo(out) == 2
    assert one_error(capsys).endswith(f"--out {out}: exists and is not a folder; "
                                      "refusing to replace it")
    assert out.read_text() == "mine"


def test_demo_keeps_notes_beside_an_old_summary(capsys, tmp_path, fast_simulator):
    out = tmp_path / "demo"
    (out / "paper").mkdir(parents=True)
    (out / "paper" / "summary.json").write_text("{}")
    (out / "paper" / "mynotes.txt").write_text("keep me")
    before = snapshot(out)
    assert demo(out) == 2
    assert "is not a pedloc output (first: paper/mynotes.txt)" in one_error(capsys)
    assert snapshot(out) == before


def test_demo_refuses_a_user_folder(capsys, tmp_path, fast_simulator):
    out = user_folder(tmp_path / "work")
    before = snapshot(out)
    assert demo(out) == 2
    assert "is not a pedloc output (first: .git/HEAD)" in one_error(capsys)
    assert snapshot(out) == before


def test_demo_replaces_its_own_output_but_not_a_note_added_to_it(capsys, tmp_path,
                                                                  fast_simulator):
    out = tmp_path / "demo"
    assert demo(out) == 0
    assert (out / MANIFEST_NAME).is_file()
    assert (out / "paper" / MANIFEST_NAME).is_file()
    assert demo(out) == 0  # an earlier demo, unchanged: replaced
    capsys.readouterr()
    (out / "paper" / "mynotes.txt").write_text("keep me")
    before = snapshot(out)
    assert demo(out) == 2
    assert "holds paper/mynotes.txt, which pedloc did not write" in one_error(capsys)
    assert snapshot(out) == before
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("earlier_demo", [False, True])
def test_interrupted_demo_leaves_no_dataset_without_evaluations(capsys, tmp_path, monkeypatch,
                                                                fast_simulator, earlier_demo):
    import pedloc.demo

    out = tmp_path / "demo"
    if earlier_demo:
        assert demo(out) == 0
    before = snapshot(out) if earlier_demo else None
    real = pedloc.demo.evaluate_dataset

    def interrupted(*args, **kwargs):
        real(*args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(pedloc.demo, "evaluate_dataset", interrupted)
    capsys.readouterr()
    assert demo(out) == 130
    assert one_error(capsys).startswith("pedloc: error: interrupted")
    assert (snapshot(out) if earlier_demo else out.exists()) == (before or False)
    assert leftovers(tmp_path) == []


def test_evaluate_inside_a_demo_then_demo_refuses_it(capsys, tmp_path, fast_simulator, ds):
    out = tmp_path / "demo"
    assert demo(out) == 0
    assert evaluate(out / "dataset", out / "paper") == 0  # its own manifest: replaceable
    capsys.readouterr()
    assert demo(out) == 2  # but the demo's manifest no longer matches paper/
    assert "changed since pedloc wrote it" in one_error(capsys)


# --- 1. data loss: simulate --out / --overwrite --------------------------------------

def simulate(out: Path, *extra: str) -> int:
    return main(["simulate", "--out", str(out), "--success", "2", "--failed", "1",
                 "--no-progress", *extra])


@pytest.fixture(scope="module")
def _simulated(module_dir: Path) -> Path:
    out = module_dir / "sim"
    assert simulate(out) == 0
    return out


@pytest.fixture
def simulated(tmp_path: Path, _simulated: Path, capsys) -> Path:
    capsys.readouterr()
    return Path(shutil.copytree(_simulated, tmp_path / "sim"))


def test_simulate_needs_overwrite_for_a_user_folder(capsys, tmp_path):
    out = user_folder(tmp_path / "work")
    before = snapshot(out)
    assert simulate(out) == 2
    assert f"--out: {out} already exists (use --overwrite to replace it)" in one_error(capsys)
    assert snapshot(out) == before


def test_simulate_overwrite_refuses_a_user_folder(capsys, tmp_path):
    out = user_folder(tmp_path / "work")
    before = snapshot(out)
    assert simulate(out, "--overwrite") == 2
    assert "is not a pedloc output (first: .git/HEAD)" in one_error(capsys)
    assert snapshot(out) == before


def test_simulate_overwrite_refuses_a_note_in_a_dataset(capsys, simulated):
    (simulated / "picks" / "notes.txt").write_text("field notes")
    before = snapshot(simulated)
    assert simulate(simulated, "--overwrite") == 2
    assert "holds picks/notes.txt, which pedloc did not write" in one_error(capsys)
    assert snapshot(simulated) == before


def test_simulate_overwrite_refuses_a_dataset_without_manifest(capsys, simulated):
    (simulated / MANIFEST_NAME).unlink()
    before = snapshot(simulated)
    assert simulate(simulated, "--overwrite") == 2
    line = one_error(capsys)
    assert "holds simulation.toml but no .pedloc-manifest.json" in line
    assert "move or delete it yourself, or choose another --out" in line
    assert snapshot(simulated) == before


def test_simulate_overwrite_replaces_its_own_dataset(capsys, simulated):
    assert simulate(simulated, "--overwrite", "--seed", "1") == 0
    assert "seed = 1" in (simulated / "simulation.toml").read_text()
    assert leftovers(simulated.parent) == []


def test_simulate_into_an_empty_folder(capsys, tmp_path, monkeypatch):
    import pedloc.simulate.writer as writer

    written = []
    monkeypatch.setattr(writer, "write_dataset", lambda result, out, **kw: written.append(out))
    monkeypatch.setattr(writer, "_write_into", None)  # nothing else may write
    (tmp_path / "empty").mkdir()
    assert main(["simulate", "--out", str(tmp_path / "empty"), "--success", "1", "--failed",
                 "0", "--no-progress", "--ideal"]) == 0
    assert written == [tmp_path / "empty"]


def test_simulate_out_a_file(capsys, tmp_path):
    (tmp_path / "ds").write_text("mine")
    assert simulate(tmp_path / "ds", "--overwrite") == 2
    assert "exists and is not a folder" in one_error(capsys)
    assert (tmp_path / "ds").read_text() == "mine"


def test_interrupted_simulate_keeps_the_earlier_dataset(capsys, simulated, monkeypatch):
    import pedloc.simulate.formats as formats

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(formats, "write_pick_csv", interrupted)
    before = snapshot(simulated)
    assert simulate(simulated, "--overwrite", "--seed", "2") == 130
    one_error(capsys)
    assert snapshot(simulated) == before
    assert leftovers(simulated.parent) == []


# --- 4. bounded work -----------------------------------------------------------------

@pytest.mark.parametrize(("options", "named"), [
    # each within its option's own ceiling (simulate.validate), the pick too long together
    (["--max-pull-speed-m-s", "1e-9"], "--pull-distance-m, --max-pull-speed-m-s"),
    (["--still-duration-s", "2500", "2500"], "--still-duration-s"),
    (["--max-acceleration-m-s2", "1e-9"], "--ramp-time-s, --max-acceleration-m-s2"),
    (["--pull-distance-m", "10", "--max-pull-speed-m-s", "1e-3"],
     "--pull-distance-m, --max-pull-speed-m-s"),
    (["--post-threshold-s", "2500", "2500"], "--post-threshold-s"),
    (["--sample-rate-hz", "1e5", "--still-duration-s", "20", "20", "--stamp-jitter-sigma-s",
      "0"], "--sample-rate-hz"),
])
def test_simulate_refuses_unbounded_picks_before_drawing(capsys, tmp_path, monkeypatch,
                                                         options, named):
    import pedloc.simulate.generate as generate

    monkeypatch.setattr(generate, "draw_pick", None)  # drawing would fail
    assert simulate(tmp_path / "sim", *options) == 2
    line = one_error(capsys)
    assert line.startswith("pedloc: error: --sample-rate-hz")
    assert named in line
    assert "at most 1e+06 are allowed" in line
    assert list(tmp_path.iterdir()) == []


# --- 3. inspect --figure -------------------------------------------------------------

def inspect(ds: Path, figure: str | Path) -> int:
    return main(["inspect", str(ds / "picks" / "p0.csv"), "--config", str(ds / "dataset.toml"),
                 "--figure", str(figure)])


def test_inspect_figure_into_a_missing_folder(capsys, ds, tmp_path):
    assert inspect(ds, tmp_path / "nope" / "f.png") == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.strip() == (f"pedloc: error: --figure {tmp_path / 'nope' / 'f.png'}: "
                                    f"folder {tmp_path / 'nope'} does not exist")
    assert not (tmp_path / "nope").exists()


@pytest.mark.parametrize(("name", "found"), [("f.xyz", "'.xyz'"), ("figure", "no extension"),
                                             ("f.png.bak", "'.bak'")])
def test_inspect_figure_with_an_unknown_format(capsys, ds, tmp_path, name, found):
    assert inspect(ds, tmp_path / name) == 2
    line = one_error(capsys)
    assert f"unknown figure format ({found}); use one of " in line
    assert ".png" in line
    assert not (tmp_path / name).exists()


def test_inspect_figure_into_a_folder_prints_what_it_wrote(capsys, ds, tmp_path):
    (tmp_path / "figs").mkdir()
    assert inspect(ds, tmp_path / "figs") == 0
    written = tmp_path / "figs" / "p0.csv.inspect.png"
    assert f"figure    {written}" in capsys.readouterr().out
    assert written.read_bytes().startswith(b"\x89PNG")
    assert [p.name for p in (tmp_path / "figs").iterdir()] == ["p0.csv.inspect.png"]


def test_inspect_figure_as_pdf(capsys, ds, tmp_path):
    assert inspect(ds, tmp_path / "f.pdf") == 0
    assert (tmp_path / "f.pdf").read_bytes().startswith(b"%PDF")


# --- 4. interrupts, in-process -------------------------------------------------------

@pytest.mark.parametrize(("signum", "code", "first"), [
    (signal.SIGINT, 130, "pedloc: error: interrupted"),
    (signal.SIGTERM, 143, "pedloc: error: terminated (SIGTERM)"),
])
def test_swallowed_interrupt_still_aborts_before_replacing_out(capsys, ds, earlier,
                                                               monkeypatch, signum, code, first):
    """A signal whose exception a library swallows (a finalizer, ``except BaseException``)
    must not let the run go on to replace --out."""
    from pedloc.solvers.paper import PaperMethod

    real = PaperMethod.fit_batch

    def swallowing(self, windows, stems, **options):
        try:
            os.kill(os.getpid(), signum)
            time.sleep(0.5)
        except BaseException:  # the defect being guarded against: swallowing it
            pass
        return real(self, windows, stems, **options)

    monkeypatch.setattr(PaperMethod, "fit_batch", swallowing)
    before = snapshot(earlier)
    assert evaluate(ds, earlier) == code
    assert one_error(capsys).startswith(first)
    assert snapshot(earlier) == before
    assert leftovers(earlier.parent) == []


def test_interrupt_while_writing_keeps_the_earlier_output(capsys, ds, earlier, monkeypatch):
    import pedloc.evaluate.report as report

    def interrupted(evaluation, path, **kwargs):
        Path(path).write_text("{half")
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "write_summary_json", interrupted)
    before = snapshot(earlier)
    assert evaluate(ds, earlier) == 130
    one_error(capsys)
    assert snapshot(earlier) == before
    assert leftovers(earlier.parent) == []


def test_default_signal_handlers_are_restored(ds, tmp_path, capsys):
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    assert evaluate(ds, tmp_path / "r") == 0
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before


# --- 4. interrupts, real subprocesses ------------------------------------------------

def run_and_signal(args: list[str], cwd: Path, watch: Path, signum: int,
                   ready: Callable[[], bool] | None = None) -> subprocess.CompletedProcess[str]:
    """Start ``python -m pedloc ARGS``; once a hidden tmp sibling of `watch` appears (it
    has started writing), send `signum`; return the finished process."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(SRC), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "pedloc", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    prefix = f".{watch.name}.tmp-"
    ready = ready or (lambda: any(p.name.startswith(prefix) for p in watch.parent.iterdir()))
    deadline = time.monotonic() + 120
    try:
        while not ready():
            if proc.poll() is not None:
                out, err = proc.communicate()
                pytest.fail(f"finished before it started writing: {proc.returncode} {err}")
            if time.monotonic() > deadline:
                pytest.fail("never started writing")
            time.sleep(0.005)
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def test_sigterm_during_evaluate_keeps_the_earlier_output(ds, earlier, tmp_path):
    before = snapshot(earlier)
    done = run_and_signal(["evaluate", str(ds), "--out", str(earlier), "--method", "paper",
                           "--no-progress"], tmp_path, earlier, signal.SIGTERM)
    assert done.returncode == 143, done.stderr
    assert done.stderr.strip() == ("pedloc: error: terminated (SIGTERM); unfinished output "
                                   "was removed, earlier output kept")
    assert snapshot(earlier) == before
    assert leftovers(earlier.parent) == []


def test_sigint_during_evaluate_keeps_the_earlier_output(ds, earlier, tmp_path):
    before = snapshot(earlier)
    done = run_and_signal(["evaluate", str(ds), "--out", str(earlier), "--method", "paper",
                           "--no-progress"], tmp_path, earlier, signal.SIGINT)
    assert done.returncode == 130, done.stderr
    assert done.stderr.strip().startswith("pedloc: error: interrupted")
    assert snapshot(earlier) == before
    assert leftovers(earlier.parent) == []


def test_sigterm_during_demo_keeps_the_earlier_demo(capsys, tmp_path, fast_simulator):
    out = tmp_path / "demo"
    assert demo(out) == 0  # a (tiny) earlier demo, with its manifests
    before = snapshot(out)
    done = run_and_signal(["demo", "--out", str(out), "--no-progress"], tmp_path, out,
                          signal.SIGTERM)
    assert done.returncode == 143, done.stderr
    assert done.stderr.strip().startswith("pedloc: error: terminated (SIGTERM)")
    assert snapshot(out) == before
    assert leftovers(tmp_path) == []


def test_sigterm_during_a_fresh_demo_leaves_nothing(tmp_path):
    out = tmp_path / "fresh"
    done = run_and_signal(["demo", "--out", str(out), "--no-progress"], tmp_path, out,
                          signal.SIGTERM)
    assert done.returncode == 143, done.stderr
    assert "Traceback" not in done.stderr
    assert not out.exists()
    assert leftovers(tmp_path) == []


def test_sigterm_during_simulate_keeps_the_earlier_dataset(simulated, tmp_path):
    before = snapshot(simulated)
    # bags are slow to write, which keeps the hidden folder in view long enough
    done = run_and_signal(["simulate", "--out", str(simulated), "--overwrite", "--success",
                           "4", "--failed", "0", "--format", "all", "--no-progress"],
                          tmp_path, simulated, signal.SIGTERM)
    assert done.returncode == 143, done.stderr
    assert done.stderr.strip().startswith("pedloc: error: terminated (SIGTERM)")
    assert snapshot(simulated) == before
    assert leftovers(simulated.parent) == []


# --- 5. provenance -------------------------------------------------------------------

def test_summary_json_carries_provenance(capsys, ds, tmp_path):
    import pedloc

    assert evaluate(ds, tmp_path / "r") == 0
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    prov = summary["provenance"]
    assert prov == {"pedloc_version": pedloc.__version__, "method": "paper", "options": {},
                    "config_sha256": config_sha256(read_config(ds / "dataset.toml"))}
    assert len(prov["config_sha256"]) == 64


def test_fit_json_carries_provenance_of_the_effective_config(capsys, ds):
    import pedloc

    pick, toml = str(ds / "picks" / "p0.csv"), str(ds / "dataset.toml")
    assert main(["fit", pick, "--config", toml, "--method", "paper", "--json"]) == 0
    plain = json.loads(capsys.readouterr().out)["provenance"]
    assert plain["pedloc_version"] == pedloc.__version__
    assert plain["method"] == "paper"
    assert plain["config_sha256"] == config_sha256(read_config(toml))
    assert main(["fit", pick, "--config", toml, "--method", "paper", "--json",
                 "--stiffness", "700"]) == 0
    stiffer = json.loads(capsys.readouterr().out)["provenance"]
    assert stiffer["config_sha256"] != plain["config_sha256"]


def test_config_hash_ignores_where_the_file_lives(tmp_path, ds):
    copy = tmp_path / "elsewhere" / "dataset.toml"
    copy.parent.mkdir()
    copy.write_text((ds / "dataset.toml").read_text() + "\n# a comment\n")
    assert config_sha256(read_config(copy)) == config_sha256(read_config(ds / "dataset.toml"))
    copy.write_text((ds / "dataset.toml").read_text().replace("632.0", "633.0"))
    assert config_sha256(read_config(copy)) != config_sha256(read_config(ds / "dataset.toml"))


def test_an_ignored_signal_stays_ignored_while_running(ds, tmp_path, capsys, monkeypatch):
    """Started under nohup (SIGTERM ignored), pedloc does not start listening to it."""
    import pedloc.evaluate.cli as evaluate_cli

    seen = []
    real = evaluate_cli.evaluate_dataset

    def watching(*args, **kwargs):
        seen.append((signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)))
        return real(*args, **kwargs)

    monkeypatch.setattr(evaluate_cli, "evaluate_dataset", watching)
    previous = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        assert evaluate(ds, tmp_path / "r") == 0
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert seen[0][0] is signal.SIG_IGN
    assert seen[0][1] not in (signal.SIG_IGN, signal.default_int_handler)  # Ctrl-C: pedloc's
