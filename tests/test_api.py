"""The Python API's front doors: a wrong type is one named line, not a traceback."""

from __future__ import annotations

from typing import Any

import pytest

import pedloc
from pedloc.errors import ConfigError, UsageError

from .conftest import EXAMPLES


@pytest.fixture(scope="module")
def ds() -> pedloc.Dataset:
    return pedloc.read_dataset(EXAMPLES)


@pytest.mark.parametrize(("call", "match"), [
    (lambda: pedloc.read_config(None),  # type: ignore[arg-type]
     r"^path: expected the path of dataset.toml, found None$"),
    (lambda: pedloc.read_config(""), r"^path: expected the path of dataset.toml, found an empty"),
    (lambda: pedloc.read_dataset(None),  # type: ignore[arg-type]
     r"^path: expected the path of a dataset folder, found None"),
    (lambda: pedloc.read_dataset(3),  # type: ignore[arg-type]
     r"^path: expected the path of a dataset folder, found a int"),
])
def test_a_path_that_is_not_a_path_is_named(call: Any, match: str) -> None:
    with pytest.raises(UsageError, match=match):
        call()


def test_read_pick_names_a_bad_path_or_config(ds: pedloc.Dataset) -> None:
    path = ds.pick_path(ds.trials[2])
    with pytest.raises(UsageError, match=r"^path: expected the path of a recording, found None$"):
        pedloc.read_pick(None, ds.config)  # type: ignore[arg-type]
    with pytest.raises(UsageError, match=r"^config: expected a pedloc Config .*found None$"):
        pedloc.read_pick(path, None)  # type: ignore[arg-type]


def test_pick_path_names_a_trial_given_by_name(ds: pedloc.Dataset) -> None:
    with pytest.raises(UsageError, match=r"found a str: dataset.trial\('pick_003'\) finds"):
        ds.pick_path("pick_003")  # type: ignore[arg-type]
    assert ds.pick_path(ds.trial("pick_003")).name == "pick_003.csv"


def test_localize_many_names_a_single_window_and_takes_a_generator(ds: pedloc.Dataset) -> None:
    pick = pedloc.read_pick(ds.pick_path(ds.trials[2]), ds.config)
    window, stem = pedloc.window_for(pick, ds.config), pedloc.stem_for(ds.config)
    with pytest.raises(UsageError, match=r"^windows: expected a sequence .* of Window, found a "
                                         r"Window$"):
        pedloc.localize_many(window, [stem])  # type: ignore[arg-type]
    with pytest.raises(UsageError, match=r"^stems: expected a sequence .* found None$"):
        pedloc.localize_many([window], None)  # type: ignore[arg-type]
    (est,) = pedloc.localize_many((w for w in [window]), iter([stem]), method="paper")
    assert est.status == "ok"


def test_an_unknown_method_is_named_without_a_command_line_flag() -> None:
    with pytest.raises(ConfigError, match=r"^method: unknown method 'nope', expected one of "):
        pedloc.get_method("nope")


def _hand_built(pick: pedloc.Pick, **changes: Any) -> pedloc.Pick:
    arrays = {name: getattr(pick, name) for name in
              ("stamp_s", "force_s", "torque_s", "sensor2world_rot", "sensor2world_pos")}
    return pedloc.Pick(**{**arrays, **changes}, source="hand-built")


def test_a_hand_built_pick_is_checked_as_a_reader_checks_it(ds: pedloc.Dataset) -> None:
    """pedloc.Pick is public: one built with a force one row short was fitted as if the
    rows matched, one whose time goes back fitted too, and one with no samples raised
    IndexError; each is now named as make_pick names it."""
    pick = pedloc.read_pick(ds.pick_path(ds.trials[2]), ds.config)
    t = pick.stamp_s.copy()
    t[[100, 101]] = t[[101, 100]]
    cases: list[tuple[dict[str, Any], str]] = [
        ({"force_s": pick.force_s[:-1]}, r"^hand-built: force has shape \(796, 3\), expected "
                                         r"\(797, 3\)$"),
        ({"stamp_s": t}, r"^hand-built: sample 101: t = .* s does not increase"),
        ({"stamp_s": pick.stamp_s[:0]}, r"^hand-built: no samples$"),
        ({"force_s": [["x", 0, 0]] * pick.n_samples}, r"^hand-built: expected arrays of numbers"),
    ]
    for changes, match in cases:
        with pytest.raises(pedloc.DataError, match=match):
            pedloc.localize(_hand_built(pick, **changes), ds.config, method="paper")


def test_a_hand_built_pick_of_lists_gets_the_readers_estimate(
        ds: pedloc.Dataset) -> None:
    pick = pedloc.read_pick(ds.pick_path(ds.trials[2]), ds.config)
    expected = pedloc.localize(pick, ds.config, method="paper").position_w
    as_lists = _hand_built(pick, **{name: getattr(pick, name).tolist() for name in
                                    ("stamp_s", "force_s", "torque_s", "sensor2world_rot",
                                     "sensor2world_pos")})
    assert pedloc.localize(as_lists, ds.config, method="paper").position_w == pytest.approx(
        expected, abs=1e-12)


def test_provenance_records_an_option_given_as_an_array(ds: pedloc.Dataset) -> None:
    """summary.json's provenance of an evaluation run with gravity_w=np.array(...) raised
    numpy's 'can only convert an array of size 1'; the array is recorded as its numbers."""
    import json

    import numpy as np

    from pedloc.provenance import provenance

    given = provenance(method="fused", options={"gravity_w": np.array([0.0, 0.0, -9.81])},
                       config=ds.config)
    as_tuple = provenance(method="fused", options={"gravity_w": (0.0, 0.0, -9.81)},
                          config=ds.config)
    assert given == as_tuple
    assert json.loads(json.dumps(given, allow_nan=False))["options"] == {
        "gravity_w": [0.0, 0.0, -9.81]}


def test_extract_window_names_an_argument_of_the_wrong_kind(ds: pedloc.Dataset) -> None:
    pick = pedloc.read_pick(ds.pick_path(ds.trials[2]), ds.config)
    signal = ds.config.signal
    with pytest.raises(UsageError, match=r"^pick: expected a pedloc Pick, found None$"):
        pedloc.extract_window(None, fruit_in_sensor=(0, 0, 0.12), signal=signal)  # type: ignore[arg-type]
    with pytest.raises(UsageError, match=r"^signal: expected a pedloc SignalConfig"):
        pedloc.extract_window(pick, fruit_in_sensor=(0, 0, 0.12), signal=None)  # type: ignore[arg-type]
    with pytest.raises(UsageError, match=r"^fruit_in_sensor: expected 3 numbers .* found \(0, 0\)$"):
        pedloc.extract_window(pick, fruit_in_sensor=(0, 0), signal=signal)
    window = pedloc.extract_window(pick, fruit_in_sensor=[0, 0, 0.12], signal=signal)
    assert window.n_samples == pedloc.window_for(pick, ds.config).n_samples


def test_a_method_and_a_localiser_can_be_copied_and_pickled(ds: pedloc.Dataset) -> None:
    """The registry's front door forwarded every missing attribute to its method, so copy
    and pickle (which look attributes up before `method` is set) recursed without end:
    a StreamingLocalizer or a method could not be sent to a worker process."""
    import copy
    import pickle

    pick = pedloc.read_pick(ds.pick_path(ds.trials[2]), ds.config)
    window, stem = pedloc.window_for(pick, ds.config), pedloc.stem_for(ds.config)
    for name in pedloc.METHODS:
        method = pickle.loads(pickle.dumps(pedloc.get_method(name)))
        assert copy.deepcopy(method).name == name
        assert method.fit(window, stem).position_w == pytest.approx(
            pedloc.get_method(name).fit(window, stem).position_w)
    from pedloc.stream import push_pick

    loc = pickle.loads(pickle.dumps(pedloc.StreamingLocalizer(ds.config)))
    assert (loc.state, loc.method) == ("waiting", "fused")
    push_pick(loc, pick)
    fresh = pedloc.StreamingLocalizer(ds.config)
    push_pick(fresh, pick)
    assert loc.final is not None
    assert fresh.final is not None
    assert loc.final.position_w == pytest.approx(fresh.final.position_w, abs=1e-12)


def test_estimates_can_be_looked_up_in_a_list(ds: pedloc.Dataset) -> None:
    """The generated __eq__ compared the position arrays, so `est in estimates` and
    `estimates.index(est)` raised numpy's 'truth value of an array is ambiguous' as soon
    as another estimate came first, and an estimate could not be hashed."""
    pick = pedloc.read_pick(ds.pick_path(ds.trials[2]), ds.config)
    first, second = (pedloc.localize(pick, ds.config, method="paper") for _ in range(2))
    estimates = [first, second]
    assert estimates.index(second) == 1
    assert second in estimates
    assert first != second
    assert len({first, second, first}) == 2
