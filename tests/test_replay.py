"""``pedloc replay``: the timeline, strict JSON, realtime pacing, and the annotated bag."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import pedloc
from pedloc.cli import main
from pedloc.replay import ESTIMATE_TOPIC, RADIUS_TOPIC, replay
from pedloc.simulate import simulate_dataset


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> pedloc.Dataset:
    """Two simulated picks: a pose CSV and an mcap bag whose pose comes at 1/4 the rate."""
    root = tmp_path_factory.mktemp("replay") / "ds"
    simulate_dataset(root, n_success=2, n_failed=0, seed=1, progress=False,
                     formats=("csv", "mcap-pose"), pose_every=4)
    return pedloc.read_dataset(root)


def _strict(line: str) -> dict:
    def no_constant(name: str) -> None:
        raise ValueError(f"not strict JSON: {name}")

    return json.loads(line, parse_constant=no_constant)


@pytest.mark.parametrize("i", [0, 1])
def test_json_timeline_ends_on_the_batch_estimate(sim: pedloc.Dataset, i: int,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    path = sim.pick_path(sim.trials[i])
    toml = str(sim.root / "dataset.toml")
    assert main(["replay", str(path), "--config", toml, "--json"]) == 0
    records = [_strict(line) for line in capsys.readouterr().out.splitlines()]
    kinds = [r["event"] for r in records]
    assert kinds[:2] == ["still", "pull_start"]
    assert kinds[-1] == "threshold"
    assert set(kinds[2:-1]) == {"estimate"}
    batch = pedloc.localize(path, sim.config)
    final = records[-1]
    assert np.linalg.norm(np.array([final["x"], final["y"], final["z"]]) - batch.position_w) <= 1e-4
    assert final["n_samples"] == batch.window.n_samples
    assert records[0]["force_n"] is None          # NaN is written as null


def test_text_timeline_names_each_event(sim: pedloc.Dataset,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    path = sim.pick_path(sim.trials[0])
    assert main(["replay", str(path), "--config", str(sim.root / "dataset.toml"),
                 "--stop-radius-cm", "30"]) == 0
    out = capsys.readouterr().out
    for text in ("still hand", "pull starts", "estimate", "STOP (sure enough)", "r95"):
        assert text in out
    assert "threshold reached" not in out
    assert all(line == line.rstrip() for line in out.splitlines())  # "still hand" was padded


def test_realtime_paces_pushes_to_the_stamps(sim: pedloc.Dataset) -> None:
    pick = pedloc.read_pick(sim.pick_path(sim.trials[0]), sim.config)
    now = [0.0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        now[0] += s

    result = replay(pick, sim.config, realtime=True, clock=lambda: now[0], sleep=sleep)
    duration = float(pick.stamp_s[-1] - pick.stamp_s[0])
    assert result.wall_s == pytest.approx(duration, rel=0.05)
    assert result.localizer.final is not None
    fast = replay(pick, sim.config, clock=lambda: 0.0, sleep=lambda s: pytest.fail("slept"))
    assert fast.localizer.final is not None


def test_annotated_bag_round_trips_through_rosbags(sim: pedloc.Dataset, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = sim.pick_path(sim.trials[1])
    out = tmp_path / "annotated"
    assert main(["replay", str(path), "--config", str(sim.root / "dataset.toml"), "--json",
                 "--out", str(out)]) == 0
    records = [_strict(line) for line in capsys.readouterr().out.splitlines()]
    fitted = [r for r in records if r["event"] in ("estimate", "threshold")]
    pick = pedloc.read_pick(path, sim.config)
    assert list(out.glob("*.mcap"))
    cfg = sim.config.ros
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {cfg.wrench_topic: "geometry_msgs/msg/WrenchStamped",
                         cfg.pose_topic: "geometry_msgs/msg/PoseStamped",
                         ESTIMATE_TOPIC: "geometry_msgs/msg/PointStamped",
                         RADIUS_TOPIC: "visualization_msgs/msg/Marker"}
        got: dict[str, list] = {t: [] for t in types}
        for conn, _, raw in reader.messages():
            got[conn.topic].append(reader.deserialize(raw, conn.msgtype))
    assert len(got[cfg.wrench_topic]) == len(got[cfg.pose_topic]) == pick.n_samples
    w0 = got[cfg.wrench_topic][0].wrench.force
    sign = sim.config.signal.force_sign
    assert (w0.x, w0.y, w0.z) == pytest.approx(tuple(pick.force_s[0] * sign))
    p0 = got[cfg.pose_topic][0].pose.position
    assert (p0.x, p0.y, p0.z) == pytest.approx(tuple(pick.sensor2world_pos[0]))
    assert len(got[ESTIMATE_TOPIC]) == len(got[RADIUS_TOPIC]) == len(fitted)
    for rec, point, marker in zip(fitted, got[ESTIMATE_TOPIC], got[RADIUS_TOPIC], strict=True):
        assert point.header.frame_id == "base"
        assert marker.header.frame_id == "base"
        assert (point.point.x, point.point.y, point.point.z) == pytest.approx(
            (rec["x"], rec["y"], rec["z"]))
        assert marker.type == 2          # SPHERE
        assert marker.scale.x == pytest.approx(2 * rec["radius95_cm"] / 100)
        assert marker.pose.position.x == pytest.approx(rec["x"])
    # the bag reads back as a pick with the recording's own samples (the header stamps
    # keep the recording's time base)
    again = pedloc.read_pick(out, sim.config)
    np.testing.assert_allclose(again.stamp_s, pick.stamp_s - pick.stamp_s[0], atol=1e-9)
    np.testing.assert_allclose(again.force_s, pick.force_s, atol=1e-12)


def test_an_existing_output_is_refused(sim: pedloc.Dataset, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "taken"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    path = sim.pick_path(sim.trials[0])
    assert main(["replay", str(path), "--config", str(sim.root / "dataset.toml"),
                 "--out", str(out)]) == 2
    assert ("is not empty and is not a pedloc output (first: mine.txt); refusing to replace it"
            in capsys.readouterr().err)
    assert [p.name for p in out.iterdir()] == ["mine.txt"]


def test_replay_out_replaces_its_own_bag_and_nothing_else(
        sim: pedloc.Dataset, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Run twice, the second replay replaces the first's bag (as evaluate --out does); a
    file, the recording replayed or a folder inside it is refused with one line and left
    as it was."""
    path = sim.pick_path(sim.trials[1])
    config = str(sim.root / "dataset.toml")
    out = tmp_path / "viz"
    assert main(["replay", str(path), "--config", config, "--out", str(out)]) == 0
    assert main(["replay", str(path), "--config", config, "--out", str(out)]) == 0
    assert pedloc.read_pick(out, sim.config).n_samples == pedloc.read_pick(path, sim.config).n_samples
    capsys.readouterr()
    (tmp_path / "notes.txt").write_text("keep me")
    assert main(["replay", str(path), "--config", config, "--out",
                 str(tmp_path / "notes.txt")]) == 2
    assert "exists and is not a folder; refusing to replace it" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "keep me"
    assert main(["replay", str(out), "--config", config, "--out", str(out)]) == 2
    assert "which it contains" in capsys.readouterr().err
    assert main(["replay", str(out), "--config", config, "--out", str(out / "inner")]) == 2
    assert "lies inside" in capsys.readouterr().err
    assert not (out / "inner").exists()
    assert list(out.glob("*.mcap"))


def test_json_ends_on_an_error_event_when_the_pick_cannot_be_read(
        sim: pedloc.Dataset, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A consumer of `replay --json` learns why there is no timeline from the stream
    itself, as it does for a pick whose threshold is never reached."""
    bad = tmp_path / "cut.csv"
    bad.write_text(sim.pick_path(sim.trials[0]).read_text()[:3000])
    assert main(["replay", str(bad), "--config", str(sim.root / "dataset.toml"),
                 "--json"]) == 1
    captured = capsys.readouterr()
    records = [_strict(line) for line in captured.out.splitlines()]
    assert len(records) == 1
    assert records[0]["event"] == "error"
    assert records[0]["status"] == "unreadable"
    assert records[0]["message"].startswith(f"{bad}: row ")
    assert captured.err.startswith(f"pedloc: error: {bad}: row ")


def test_a_stop_radius_with_the_papers_method_is_refused(
        sim: pedloc.Dataset, capsys: pytest.CaptureFixture[str]) -> None:
    """It gives no running estimate to stop on, so the option silently did nothing."""
    path = sim.pick_path(sim.trials[0])
    assert main(["replay", str(path), "--config", str(sim.root / "dataset.toml"), "--method",
                 "paper", "--stop-radius-cm", "5"]) == 2
    assert capsys.readouterr().err.startswith(
        "pedloc: error: --stop-radius-cm: the paper's method gives no running estimate")
