"""The real-tree effects of the simulator, each alone on the ideal rig, on hand-checkable
cases: stem exit off the centre line, stem length, end moments, anisotropic branch,
sensor calibration error, systematic grasp offset, stick-slip; and the presets."""

from __future__ import annotations

import math
import tomllib
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from pedloc.errors import ConfigError
from pedloc.frames import quat_to_matrix
from pedloc.simulate import SimParams, SimPick, simulate_dataset, simulate_picks
from pedloc.simulate.params import PAPER_PROXY_FIT, PRESETS, preset_params

IDEAL = SimParams().idealised()


def _run(n_success: int = 3, n_failed: int = 0, seed: int = 5, **changes: object):
    params = replace(IDEAL, **changes)  # type: ignore[arg-type]
    return simulate_picks(n_success=n_success, n_failed=n_failed, seed=seed, progress=False,
                          params=params)


def _tared_world(sim: SimPick) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rotation, {S}'s origin, and the wrench tared on the first sample, in {W}."""
    rot = quat_to_matrix(sim.sensor2world_quat)
    force = np.einsum("nij,nj->ni", rot, sim.force_s - sim.force_s[0])
    torque = np.einsum("nij,nj->ni", rot, sim.torque_s - sim.torque_s[0])
    return rot, sim.sensor2world_pos, force, torque


def _exit_point(sim: SimPick) -> np.ndarray:
    """Where the stem leaves the fruit, for a rigid grasp (the fruit moves with the hand)."""
    rot = quat_to_matrix(sim.sensor2world_quat)
    fis = np.asarray(sim.truth.fruit_in_sensor_true_s)
    return sim.sensor2world_pos + rot @ fis + np.asarray(sim.truth.attach_offset_w)


def test_stem_exit_off_the_centre_line_moves_the_line_of_action() -> None:
    """Exit 30° off the centre-r_O line: the tared force passes through the exit point and
    r_O, and, as the pull starts, misses the fruit centre by l R sin ψ / l_s (the triangle
    centre, exit, r_O at rest)."""
    res = _run(stem_at_surface=True, cavity_angle_deg=(30.0, 30.0))
    for sim in res.picks:
        tr = sim.truth
        assert tr.cavity_angle_deg == 30.0
        _, origin, force, torque = _tared_world(sim)
        p = _exit_point(sim)
        r_o = np.asarray(tr.r_o_w)
        magnitude = np.linalg.norm(force, axis=1)
        pulled = magnitude > 1e-3
        d = r_o - p[pulled]
        f = force[pulled]
        along = np.einsum("ij,ij->i", f, d) / (np.linalg.norm(f, axis=1) * np.linalg.norm(d, axis=1))
        np.testing.assert_allclose(along, 1.0, atol=1e-9)
        # the moment about the exit point vanishes: the line passes through it
        np.testing.assert_allclose(torque[pulled] - np.cross(p[pulled] - origin[pulled], f), 0.0,
                                   atol=1e-8)
        centre = p[pulled] - np.asarray(tr.attach_offset_w)
        miss = np.linalg.norm(np.cross(centre - r_o, f), axis=1) / np.linalg.norm(f, axis=1)
        expected = tr.rest_length_m * tr.fruit_radius_m * math.sin(math.radians(30.0)) / tr.stem_rest_m
        starting = magnitude[pulled] < 0.05       # the fruit moved < 0.1 mm
        assert starting.any()
        np.testing.assert_allclose(miss[starting], expected, rtol=1e-2)
        assert expected > 0.01
        assert miss.min() > 0.01


def test_stem_length_sets_l_through_radius_and_exit_angle() -> None:
    """l = R cos ψ + sqrt(l_s² - R² sin² ψ): r_O stays on the centre line, l_s from the
    exit point; with a spread of centimetres, not ±5 mm."""
    res = _run(n_success=8, stem_at_surface=True, cavity_angle_deg=(20.0, 20.0),
               stem_length_m=(0.015, 0.04))
    lengths = []
    for sim in res.picks:
        tr = sim.truth
        r, ls, psi = tr.fruit_radius_m, tr.stem_length_m, math.radians(20.0)
        assert 0.015 <= ls <= 0.04
        assert tr.rest_length_m == pytest.approx(r * math.cos(psi)
                                                 + math.sqrt(ls**2 - (r * math.sin(psi))**2))
        p0 = np.asarray(tr.fruit0_w) + np.asarray(tr.attach_offset_w)
        assert np.linalg.norm(np.asarray(tr.r_o_w) - p0) == pytest.approx(ls)
        assert tr.stem_rest_m == pytest.approx(ls)
        lengths.append(tr.rest_length_m)
    assert max(lengths) - min(lengths) > 0.012


def test_end_moments_turn_the_stem_wrench_off_a_pure_pull() -> None:
    """Bending k_n = 0.2 N m/rad at the node, k_c = 0.1 N m/rad at the cavity (rigid grasp
    and branch): the tared wrench is the stem's axial pull plus, across the stem,
    (k_n + k_c) sin φ / |d| at the exit point, and the pure moment k_c (e0 × e) — φ the
    stem's turn from its rest direction e0."""
    res = _run(n_success=3, stem_at_surface=True, node_bending_nm_rad=(0.2, 0.2),
               cavity_bending_nm_rad=(0.1, 0.1))
    for sim in res.picks:
        tr = sim.truth
        _, origin, force, torque = _tared_world(sim)
        p = _exit_point(sim)
        r_o = np.asarray(tr.r_o_w)
        d = r_o - p
        dn = np.linalg.norm(d, axis=1)
        e = d / dn[:, None]
        e0 = e[0]
        taut = dn > tr.stem_rest_m + 1e-4
        assert taut.sum() > 20
        turn = np.cross(e0, e[taut])
        across = force[taut] - np.einsum("ij,ij->i", force[taut], e[taut])[:, None] * e[taut]
        expected = -np.cross(e[taut], 0.3 * turn) / dn[taut, None]
        np.testing.assert_allclose(across, expected, atol=1e-8)
        moment_at_exit = torque[taut] - np.cross(p[taut] - origin[taut], force[taut])
        np.testing.assert_allclose(moment_at_exit, 0.1 * turn, atol=1e-9)
        assert np.linalg.norm(turn, axis=1).max() > 0.05            # the stem did turn
        assert tr.stem_force_angle_at_threshold_deg > 0.5
        assert tr.cavity_moment_at_threshold_nm > 0.0


def test_pivot_friction_adds_a_bounded_moment() -> None:
    """Coulomb friction alone at the cavity (0.01 N m): the pure moment on the hand is at
    most 0.01 N m and reaches it once the stem has turned."""
    res = _run(n_success=3, stem_at_surface=True, cavity_friction_nm=(0.01, 0.01))
    for sim in res.picks:
        _, origin, force, torque = _tared_world(sim)
        p = _exit_point(sim)
        moment = np.linalg.norm(torque - np.cross(p - origin, force), axis=1)
        assert moment.max() <= 0.01 + 1e-9
        assert moment.max() > 0.0099


def test_anisotropic_branch_moves_r_o_as_its_compliance_says() -> None:
    """Branch 200 N/m across its axis, 2e4 N/m along it: under the stem's pull F the node
    moves by -K_b⁻¹ F (towards the fruit), a hundred times less along the axis than across."""
    res = _run(n_success=3, branch_stiffness_across_n_m=(200.0, 200.0),
               branch_stiffness_along_n_m=(2e4, 2e4))
    for sim in res.picks:
        tr = sim.truth
        b = np.asarray(tr.branch_dir_w)
        assert np.linalg.norm(b) == pytest.approx(1.0)
        kb = 200.0 * (np.eye(3) - np.outer(b, b)) + 2e4 * np.outer(b, b)
        moved = sim.state.branch_point_w - np.asarray(tr.r_o_w)
        force = sim.state.stem_force_w
        np.testing.assert_allclose(moved, -np.linalg.solve(kb, force.T).T, atol=1e-9)
        i = int(np.argmax(np.linalg.norm(force, axis=1)))
        f_along = abs(force[i] @ b)
        f_across = np.linalg.norm(force[i] - (force[i] @ b) * b)
        assert abs(moved[i] @ b) == pytest.approx(f_along / 2e4, rel=1e-6)
        assert np.linalg.norm(moved[i] - (moved[i] @ b) * b) == pytest.approx(f_across / 200.0,
                                                                            rel=1e-6)
        assert tr.branch_shift_at_threshold_m > 0.005


def test_sensor_crosstalk_is_one_matrix_per_dataset(tmp_path: Path) -> None:
    """W_recorded = M W_true with one M per dataset, drawn from the seed, written to
    simulation.toml; noise-free, the recording is exactly M times the true wrench."""
    params = replace(IDEAL, sensor_crosstalk=0.01)
    res = simulate_dataset(tmp_path / "d", n_success=2, n_failed=1, seed=3, params=params,
                           progress=False)
    m = res.sensor_matrix
    assert 0.001 < np.abs(m - np.eye(6)).max() < 0.06
    for sim in res.picks:
        true = np.column_stack([sim.state.force_clean_s, sim.state.torque_clean_s])
        np.testing.assert_allclose(np.column_stack([sim.force_s, sim.torque_s]), true @ m.T,
                                   atol=1e-12)
    drawn = tomllib.loads((tmp_path / "d" / "simulation.toml").read_text())["drawn"]
    np.testing.assert_array_equal(np.asarray(drawn["sensor_matrix"]), m)
    again = simulate_picks(n_success=1, n_failed=0, seed=3, params=params, progress=False)
    np.testing.assert_array_equal(again.sensor_matrix, m)
    other = simulate_picks(n_success=1, n_failed=0, seed=4, params=params, progress=False)
    assert not np.array_equal(other.sensor_matrix, m)


def test_grasp_offset_is_the_same_on_every_pick() -> None:
    """A 4 mm systematic offset: every pick's fruit sits 4 mm off fruit_in_sensor in the
    same direction, plus its own scatter."""
    res = _run(n_success=3, n_failed=1, grasp_offset_m=0.004, fruit_offset_sigma_m=0.001)
    offsets = {sim.truth.grasp_offset_s for sim in res.picks}
    assert len(offsets) == 1
    (offset,) = offsets
    assert np.linalg.norm(offset) == pytest.approx(0.004)
    nominal = np.asarray(res.nominal.fruit_in_sensor)
    for sim in res.picks:
        tr = sim.truth
        np.testing.assert_allclose(np.asarray(tr.fruit_in_sensor_true_s),
                                   nominal + np.asarray(offset) + np.asarray(tr.fruit_offset_s))
        rot = quat_to_matrix(sim.sensor2world_quat)
        fruit = sim.sensor2world_pos + np.einsum("nij,j->ni", rot, tr.fruit_in_sensor_true_s)
        np.testing.assert_allclose(sim.state.fruit_w, fruit, atol=1e-12)  # rigid grasp


def test_failed_seat_offset_moves_the_fitted_r_o_by_the_offset() -> None:
    """A failed grasp held 5 cm out at the fingertips: the fruit and the stem force are
    where they were, the hand 5 cm further back along z_S; held grasps are unchanged. The
    paper's model, given the seated fruit_in_sensor, then fits the force exactly with r_O
    moved by the offset, -5 cm along z_S (hand check: F depends on r_O - r_a only)."""
    import pedloc

    from .conftest import config_for, to_pick

    res = _run(n_success=1, n_failed=2, seed=3, failed_seat_offset_m=(0.05, 0.05))
    plain = _run(n_success=1, n_failed=2, seed=3)
    np.testing.assert_array_equal(res.outcome("success")[0].force_s,
                                  plain.outcome("success")[0].force_s)
    config = config_for(res)
    for sim, ref in zip(res.outcome("failed"), plain.outcome("failed"), strict=True):
        rot = quat_to_matrix(sim.sensor2world_quat)
        z_s = rot[0][:, 2]
        np.testing.assert_allclose(np.asarray(sim.truth.fruit_in_sensor_true_s),
                                   np.asarray(ref.truth.fruit_in_sensor_true_s) + [0, 0, 0.05])
        np.testing.assert_allclose(sim.state.stem_force_w, ref.state.stem_force_w, atol=1e-9)
        np.testing.assert_allclose(sim.sensor2world_pos, ref.sensor2world_pos - 0.05 * z_s,
                                   atol=1e-12)
        est = pedloc.localize(to_pick(sim), config, method="paper")
        np.testing.assert_allclose(est.position_w - np.asarray(sim.truth.r_o_w), -0.05 * z_s,
                                   atol=2e-4)
        assert est.final_mse < 1e-6


def test_failed_grasps_slip_in_plateaus() -> None:
    """Stick-slip (slide 1.5 cm, +1 N per re-stick) on failed grasps: while the fruit slides
    on a plateau, the stem's pull is flat at f_y + k Δf (k plateaus passed) for tenths of a
    second, then it sticks and rises; held grasps are unchanged."""
    changes = dict(grasp_stiffness_failed_n_m=(300.0, 300.0),
                   grasp_rot_stiffness_failed_nm_rad=(1.0, 1.0),
                   slip_threshold_failed_n=(2.0, 2.0), slip_hardening_n_m=(0.0, 0.0),
                   stick_slip_slide_m=(0.015, 0.015), stick_slip_step_n=(1.0, 1.0),
                   tension_threshold_n=6.0)
    res = _run(n_success=1, n_failed=3, seed=2, **changes)
    plain = _run(n_success=1, n_failed=0, seed=2,
                 **{k: v for k, v in changes.items() if not k.startswith("stick")})
    # the held pick's equilibrium is the same, to rounding (the last picks of a step are
    # solved in plain floats, the others in arrays)
    np.testing.assert_allclose(res.outcome("success")[0].force_s, plain.picks[0].force_s,
                               rtol=0, atol=1e-12)
    for sim in res.outcome("failed"):
        st = sim.state
        alpha = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(st.slip_w, axis=0),
                                                                axis=1))])
        sliding = np.concatenate([[False], np.diff(alpha) > 1e-7])
        frac = alpha / 0.015 - np.floor(alpha / 0.015)
        flat = sliding & (frac < 0.75) & (frac > 0.05)
        assert flat.sum() > 20
        load = np.linalg.norm(st.stem_force_w, axis=1)
        np.testing.assert_allclose(load[flat], 2.0 + np.floor(alpha[flat] / 0.015), atol=1e-6)
        # the longest plateau lasts tenths of a second
        runs, run = [], 0
        for f in flat:
            run = run + 1 if f else 0
            runs.append(run)
        assert max(runs) * 0.002 >= 0.1


def test_presets_name_only_options_and_turn_every_effect_on() -> None:
    """Every preset entry is a simulate option; orchard turns each real-tree effect on and
    leaves the reference dataset's defaults alone."""
    names = {f.name for f in fields(SimParams)}
    for preset in PRESETS.values():
        assert set(preset) <= names
    assert set(PAPER_PROXY_FIT) == set(PRESETS["paper_proxy"])   # each fitted value says how
    orchard = preset_params("orchard")
    for name in ("cavity_angle_deg", "stem_length_m", "node_bending_nm_rad", "node_friction_nm",
                 "cavity_bending_nm_rad", "cavity_friction_nm", "branch_stiffness_across_n_m",
                 "branch_stiffness_along_n_m", "stick_slip_slide_m", "stick_slip_step_n"):
        assert getattr(orchard, name)[1] > 0, name
    assert orchard.sensor_crosstalk > 0
    assert orchard.grasp_offset_m > 0
    assert SimParams().cavity_angle_deg == (0.0, 0.0)
    assert preset_params("orchard", grasp_offset_m=0.0).grasp_offset_m == 0.0
    with pytest.raises(ConfigError, match="--preset: unknown preset 'forest'"):
        preset_params("forest")


def test_orchard_preset_simulates() -> None:
    """A few orchard picks solve to equilibrium and record what each effect drew."""
    res = simulate_picks(n_success=2, n_failed=2, seed=1, progress=False,
                         params=preset_params("orchard"))
    for sim in res.picks:
        tr = sim.truth
        assert tr.newton_max_residual < 1e-8
        assert 15.0 <= tr.cavity_angle_deg <= 47.0
        assert tr.branch_stiffness_across_n_m > 0
        assert tr.node_bending_nm_rad > 0
        assert (tr.stick_slip_slide_m > 0) == (tr.outcome == "failed")


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"stem_length_m": (0.0, 0.03)}, r"--stem-length-m: 0 means off"),
    ({"branch_stiffness_across_n_m": (200.0, 300.0)}, r"give both"),
    ({"cavity_angle_deg": (0.0, 120.0)}, r"--cavity-angle-deg: expected values in"),
    ({"sensor_crosstalk": -0.1}, r"--sensor-crosstalk: expected a non-negative"),
    ({"node_friction_nm": (-1.0, 0.0)}, r"--node-friction-nm: expected non-negative"),
    ({"failed_seat_offset_m": (-0.01, 0.0)}, r"--failed-seat-offset-m: expected non-negative"),
])
def test_bad_tree_parameters_name_the_option(kwargs: dict[str, object], message: str) -> None:
    """Bad values of the new options are refused with the option's name."""
    with pytest.raises(ConfigError, match=message):
        SimParams(**kwargs)  # type: ignore[arg-type]
