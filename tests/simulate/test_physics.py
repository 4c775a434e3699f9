"""The simulator's mechanics: solved equilibrium, consistent wrench, pull profile."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pedloc.frames import quat_to_matrix, wrench_sensor_from_world
from pedloc.simulate import SimParams, SimResult, simulate_picks
from pedloc.simulate.equilibrium import residual
from pedloc.simulate.grasp import Grasp
from pedloc.simulate.physics import (
    GRAVITY_W,
    PlantBatch,
    PullProfile,
    nominal_pull_to_threshold,
    rotate,
)

unit3 = st.tuples(*[st.floats(-1, 1)] * 3).map(np.array).filter(lambda v: np.linalg.norm(v) > 0.1)


def _plant(rng: np.random.Generator, n: int) -> tuple[PlantBatch, Grasp]:
    plant = PlantBatch(
        tree_w=rng.normal(size=(n, 3)) * 0.05 + [0.6, 0.0, 0.5],
        stem_stiffness=rng.uniform(400, 800, n), branch_stiffness=rng.uniform(1500, 4000, n),
        stem_rest_m=rng.uniform(0.03, 0.05, n), attach_offset_w=rng.normal(size=(n, 3)) * 0.02,
        fruit_mass_kg=rng.uniform(0.15, 0.25, n), gripper_mass_kg=np.ones(n),
        grasp_stiffness=rng.uniform(150, 400, n), grasp_rot_stiffness=rng.uniform(0.5, 2, n),
        slip_threshold=rng.uniform(1, 3, n), slip_hardening=rng.uniform(60, 200, n),
        stem_friction=np.zeros(n), stem_friction_stiffness=np.full(n, 20000.0),
        anchor0_w=rng.normal(size=(n, 3)) * 0.01 + [0.6, 0.0, 0.42],
    )
    grasp = Grasp(kt=plant.grasp_stiffness, kr=plant.grasp_rot_stiffness,
                  fy=plant.slip_threshold, h=plant.slip_hardening, sigma0=plant.settled_load_w,
                   rigid_t=np.zeros(n, bool), rigid_r=np.zeros(n, bool))
    return plant, grasp


def _assert_jacobian(jac: np.ndarray, w: np.ndarray, th: np.ndarray, args: tuple,
                     h: float) -> None:
    """`jac` against central differences of the residual in (w, θ)."""
    x0 = np.concatenate([w, th], axis=1)
    for j in range(6):
        xp, xm = x0.copy(), x0.copy()
        xp[:, j] += h
        xm[:, j] -= h
        rp = residual(xp[:, :3], xp[:, 3:], *args)[0]
        rm = residual(xm[:, :3], xm[:, 3:], *args)[0]
        np.testing.assert_allclose(jac[:, :, j], (rp - rm) / (2 * h), rtol=1e-5, atol=1e-4)


def test_jacobian_matches_finite_differences() -> None:
    """Newton's Jacobian is the exact derivative of the residual (taut stem, slipping grasp)."""
    rng = np.random.default_rng(1)
    n = 6
    plant, grasp = _plant(rng, n)
    anchor = plant.anchor0_w + [0.0, 0.0, -0.03]
    acc = rng.normal(size=(n, 3))
    w = rng.normal(size=(n, 3)) * 0.02
    th = rng.normal(size=(n, 3)) * 0.2
    slip = rng.normal(size=(n, 3)) * 0.005
    alpha = np.full(n, 0.01)
    args = (anchor, acc, slip, alpha, plant, grasp, plant.series_stiffness)
    r0, jac, *_ = residual(w, th, *args)
    assert np.all(np.linalg.norm(plant.tree_w - anchor - w, axis=1) > plant.stem_rest_m)
    _assert_jacobian(jac, w, th, args, h=1e-7)
    assert np.isfinite(r0).all()


def test_jacobian_matches_finite_differences_with_stem_friction() -> None:
    """With friction along the stem, sticking or sliding, the Jacobian stays exact."""
    from dataclasses import replace

    rng = np.random.default_rng(3)
    n = 6
    plant, grasp = _plant(rng, n)
    plant = replace(plant, stem_friction=np.full(n, 0.8))
    anchor = plant.anchor0_w + [0.0, 0.0, -0.03]
    acc = rng.normal(size=(n, 3))
    w = rng.normal(size=(n, 3)) * 0.02
    th = rng.normal(size=(n, 3)) * 0.2
    slip = np.zeros((n, 3))
    alpha = np.zeros(n)
    ext = np.linalg.norm(plant.tree_w - anchor - w - rotate(th, plant.attach_offset_w)[0],
                         axis=1) - plant.stem_rest_m
    assert np.all(ext > 0)
    # half the picks stick (|k_f (e - e_s)| < F_c), half slide
    slider = ext - np.where(np.arange(n) % 2 == 0, 0.2, 3.0) * 0.8 / 20000.0
    args = (anchor, acc, slip, alpha, plant, grasp, plant.series_stiffness, slider)
    _, jac, *_, slider_new = residual(w, th, *args)
    np.testing.assert_array_equal(slider_new[::2], slider[::2])          # stuck: unmoved
    np.testing.assert_allclose(20000.0 * (ext - slider_new)[1::2], 0.8)  # slid: at F_c
    _assert_jacobian(jac, w, th, args, h=1e-8)


def test_stem_friction_adds_a_coulomb_force_along_the_stem() -> None:
    """Ideal pick but for friction F_c = 1 N along the stem (stick stiffness k_f): the
    tared force stays along d, with magnitude k (|d| - l) + min(k_f (|d| - l), F_c) while
    the stem lengthens (hand-computed from the true r_O and the fruit's path)."""
    from dataclasses import replace

    params = replace(SimParams().idealised(), stem_friction_n=(1.0, 1.0))
    res = simulate_picks(n_success=3, n_failed=0, seed=11, progress=False, params=params)
    fis = np.asarray(res.nominal.fruit_in_sensor)
    for sim in res.picks:
        tr = sim.truth
        assert tr.stem_friction_n == 1.0
        rot = quat_to_matrix(sim.sensor2world_quat)
        fruit = sim.sensor2world_pos + np.einsum("nij,j->ni", rot, fis)
        d = np.asarray(tr.r_o_w) - fruit
        dn = np.linalg.norm(d, axis=1, keepdims=True)
        ext = np.maximum(dn - tr.rest_length_m, 0.0)
        assert np.all(np.diff(dn[:, 0]) >= -1e-15)         # a monotone pull
        magnitude = tr.stiffness_n_m * ext + np.minimum(20000.0 * ext, 1.0)
        tared = np.einsum("nij,nj->ni", rot, sim.force_s - sim.force_s[0])
        np.testing.assert_allclose(tared, magnitude * d / dn, atol=1e-8)
        taut = ext[:, 0] > 1e-9                            # pulling (not still)
        assert (20000.0 * ext[taut] > 1.0).mean() > 0.9    # mostly sliding: F_c on top


@given(theta=st.tuples(*[st.floats(-2, 2)] * 3).map(np.array), v=unit3)
@settings(max_examples=40, deadline=None)
def test_rotation_matches_rodrigues(theta: np.ndarray, v: np.ndarray) -> None:
    """exp([θ]x) v agrees with scipy's rotation, down to tiny angles."""
    from scipy.spatial.transform import Rotation

    for th in (theta, theta * 1e-5):
        rotated, _ = rotate(th[None], v[None])
        np.testing.assert_allclose(rotated[0], Rotation.from_rotvec(th).apply(v), atol=1e-13)


@given(stem=unit3, pull=unit3)
@settings(max_examples=50, deadline=None)
def test_nominal_travel_reaches_threshold(stem: np.ndarray, pull: np.ndarray) -> None:
    """The nominal travel stretches a nominal stem to exactly the threshold force."""
    u, d = stem / np.linalg.norm(stem), pull / np.linalg.norm(pull)
    x = nominal_pull_to_threshold(u[None], d[None], rest_length_m=0.08, stiffness_n_m=632.0,
                                  threshold_n=5.0)[0]
    assert x > 0
    length = np.linalg.norm(0.08 * u - x * d)
    assert 632.0 * (length - 0.08) == pytest.approx(5.0, rel=1e-9)


def test_pull_profile_is_smooth() -> None:
    """The ramp's displacement, speed and acceleration are consistent and continuous."""
    prof = PullProfile(start_s=np.array([0.3]), ramp_s=np.array([0.1]),
                       speed_m_s=np.array([0.02]), direction_w=np.array([[0.0, 0.0, -1.0]]))
    t = np.linspace(0, 1, 20001)[:, None]
    s, v, a = (x[:, 0] for x in prof.along(t))
    dt = t[1, 0] - t[0, 0]
    np.testing.assert_allclose(np.gradient(s, dt), v, atol=1e-5)
    np.testing.assert_allclose(np.gradient(v, dt), a, atol=5e-3)
    assert np.all(np.diff(s) >= 0)
    assert s[t[:, 0] < 0.3].max() == 0.0
    assert v.max() == pytest.approx(0.02)
    assert np.abs(np.diff(v)).max() <= 0.02 * np.pi / 0.2 * dt * (1 + 1e-9)
    assert prof.time_at(0.15)[0] == pytest.approx(0.3 + 0.05 + 0.15 / 0.02)


def test_equilibrium_holds_in_the_saved_state(default_result: SimResult) -> None:
    """Recomputed from the saved state, the fruit's forces and moments balance at every sample."""
    for sim in default_result.picks[:30]:
        tr, st_ = sim.truth, sim.state
        kt, kr = tr.grasp_stiffness_n_m, tr.grasp_rot_stiffness_nm_rad
        grasp_force = kt * (st_.deflection_w - st_.slip_w)
        load = st_.stem_force_w + tr.fruit_mass_kg * (GRAVITY_W - st_.hand_acc_w)
        np.testing.assert_allclose(load, grasp_force, atol=1e-8)
        moment = np.cross(st_.attach_w - st_.fruit_w, st_.stem_force_w)
        np.testing.assert_allclose(moment, kr * st_.rotation_w, atol=1e-10)
        # The stem pulls along r_O -> attachment, only in tension, in series with the branch.
        d = np.asarray(tr.r_o_w) - st_.attach_w
        dist = np.linalg.norm(d, axis=1)
        rest = tr.rest_length_m - tr.fruit_radius_m
        expected = tr.series_stiffness_n_m * np.maximum(dist - rest, 0.0)
        np.testing.assert_allclose(np.linalg.norm(st_.stem_force_w, axis=1), expected, atol=1e-9)


def test_slack_first_pulls_give_no_force_until_taut(default_result: SimResult) -> None:
    """A pull against the stem first slackens it: zero stem force for a while, then tension."""
    slack = [p for p in default_result.picks if p.truth.pull_stem_cosine < -0.2]
    assert slack, "the default dataset has pulls that first slacken the stem"
    for sim in slack:
        # Half-way through the slack phase (the fruit has moved l |cos| towards r_O).
        travel = np.linalg.norm(sim.sensor2world_pos - sim.sensor2world_pos[0], axis=1)
        mid = int(np.argmin(np.abs(travel - sim.truth.rest_length_m * -sim.truth.pull_stem_cosine)))
        f = np.linalg.norm(sim.state.stem_force_w, axis=1)
        assert f[mid] == 0.0
        assert np.linalg.norm(np.asarray(sim.truth.r_o_w) - sim.state.attach_w[mid]) < (
            sim.truth.rest_length_m - sim.truth.fruit_radius_m)
        assert f[-1] > 4.0


def test_static_torque_is_com_cross_weight(default_result: SimResult) -> None:
    """Before the pull (no stem force, no motion) the torque is Σ r_com × weight, from truth alone."""
    for sim in default_result.picks[:20]:
        tr = sim.truth
        rot = quat_to_matrix(sim.sensor2world_quat[0])
        g_s = rot.T @ GRAVITY_W
        fruit_s = (np.asarray(SimParams().nominal_fruit_in_sensor_m) + tr.fruit_offset_s
                   + (rot.T @ (tr.fruit_mass_kg * GRAVITY_W / tr.grasp_stiffness_n_m)))
        com_s = np.asarray(tr.gripper_com_s)
        torque = np.cross(fruit_s, tr.fruit_mass_kg * g_s) + np.cross(com_s, tr.gripper_mass_kg * g_s)
        force = (tr.fruit_mass_kg + tr.gripper_mass_kg) * g_s
        still = sim.state.time_s < tr.pull_start_s
        np.testing.assert_allclose(sim.state.torque_clean_s[still],
                                   np.broadcast_to(torque, (still.sum(), 3)), atol=1e-12)
        np.testing.assert_allclose(sim.state.force_clean_s[still],
                                   np.broadcast_to(force, (still.sum(), 3)), atol=1e-12)


def test_torque_agrees_with_points_of_application(default_result: SimResult) -> None:
    """τ_S from the loads' points in {W} moved by the wrench adjoint (pedloc.frames) matches."""
    for sim in default_result.picks[::7]:
        s, tr = sim.state, sim.truth
        load = GRAVITY_W - s.hand_acc_w
        f_w = s.stem_force_w + (tr.fruit_mass_kg + tr.gripper_mass_kg) * load
        tau_w = (np.cross(s.attach_w, s.stem_force_w) + np.cross(s.fruit_w, tr.fruit_mass_kg * load)
                 + np.cross(s.gripper_com_w, tr.gripper_mass_kg * load))
        rot = quat_to_matrix(sim.sensor2world_quat)
        f_s, tau_s = wrench_sensor_from_world(rot, sim.sensor2world_pos, f_w, tau_w)
        np.testing.assert_allclose(f_s, s.force_clean_s, atol=1e-9)
        np.testing.assert_allclose(tau_s, s.torque_clean_s, atol=1e-9)
        # The recording is the clean wrench plus bias, drift and white noise.
        resid = sim.force_s - s.force_clean_s - tr.force_bias_s - np.outer(s.time_s, tr.force_drift_s)
        assert resid.std() == pytest.approx(tr.force_noise_n, rel=0.2)


def test_stem_force_line_passes_through_the_attachment() -> None:
    """Rigid grasp, stem at the surface: the tared wrench is a force through the surface point."""
    params = SimParams().idealised()
    from dataclasses import replace

    res = simulate_picks(n_success=4, n_failed=0, seed=5, progress=False,
                         params=replace(params, stem_at_surface=True))
    for sim in res.picks:
        tr = sim.truth
        rot = quat_to_matrix(sim.sensor2world_quat[0])
        attach_s = np.asarray(SimParams().nominal_fruit_in_sensor_m) + rot.T @ tr.attach_offset_w
        df = sim.force_s - sim.force_s[0]
        dtau = sim.torque_s - sim.torque_s[0]
        np.testing.assert_allclose(dtau, np.cross(attach_s, df), atol=1e-12)
        assert np.linalg.norm(df, axis=1).max() > 5.0


def test_ideal_force_is_the_papers_model() -> None:
    """In ideal mode the tared force is k(|d| − l) d/|d| with the true r_O, to 1e-9 N."""
    res = simulate_picks(n_success=6, n_failed=2, seed=11, ideal=True, progress=False)
    fis = np.asarray(res.nominal.fruit_in_sensor)
    for sim in res.picks:
        tr = sim.truth
        assert tr.stiffness_n_m == res.nominal.stiffness
        assert tr.rest_length_m == res.nominal.rest_length
        rot = quat_to_matrix(sim.sensor2world_quat)
        fruit = sim.sensor2world_pos + np.einsum("nij,j->ni", rot, fis)
        d = np.asarray(tr.r_o_w) - fruit
        dn = np.linalg.norm(d, axis=1, keepdims=True)
        model = tr.stiffness_n_m * (dn - tr.rest_length_m) * d / dn
        tared = np.einsum("nij,nj->ni", rot, sim.force_s - sim.force_s[0])
        np.testing.assert_allclose(tared, model, atol=1e-9)
        assert np.all(np.diff(dn[:, 0]) >= -1e-15)  # the stem only lengthens
        np.testing.assert_array_equal(sim.probe_w, tr.r_o_w)
        np.testing.assert_allclose(np.diff(sim.stamps_s), 1 / 500, rtol=1e-9)


def _tree_plant(rng: np.random.Generator, n: int, *, staircase: bool = True,
                frictions: bool = True) -> tuple[PlantBatch, Grasp]:
    """A batch with every real-tree term on: end moments, anisotropic branch, stick-slip."""
    from dataclasses import replace

    from pedloc.simulate.physics import TreeTerms

    plant, grasp = _plant(rng, n)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    across, along = rng.uniform(100, 400, n), rng.uniform(5e3, 2e4, n)
    kb = (across[:, None, None] * (np.eye(3) - axis[:, :, None] * axis[:, None, :])
          + along[:, None, None] * axis[:, :, None] * axis[:, None, :])
    e0 = rng.normal(size=(n, 3))
    e0 /= np.linalg.norm(e0, axis=1, keepdims=True)
    on = 1.0 if frictions else 0.0
    tree = TreeTerms(
        stem_dir0_w=e0, branch_matrix=kb, branch_rigid=np.arange(n) == 0,
        node_bending=rng.uniform(0.02, 0.7, n), cavity_bending=rng.uniform(0.02, 0.7, n),
        node_friction=on * rng.uniform(0.005, 0.02, n),
        cavity_friction=on * rng.uniform(0.005, 0.02, n), pivot_stick=np.full(n, 5.0),
        stick_slip_slide=np.full(n, 0.01 if staircase else 0.0),
        stick_slip_step=np.full(n, 1.0 if staircase else 0.0))
    return replace(plant, tree=tree, slip_hardening=np.zeros(n)), replace(grasp, h=np.zeros(n))


def _assert_tree_jacobian(x: np.ndarray, args: tuple, h: float) -> None:
    from pedloc.simulate.tree import residual_tree

    def res(v: np.ndarray) -> np.ndarray:
        return residual_tree(v[:, :3], v[:, 3:6], v[:, 6:], *args)[0]

    jac = residual_tree(x[:, :3], x[:, 3:6], x[:, 6:], *args)[1]
    for j in range(9):
        xp, xm = x.copy(), x.copy()
        xp[:, j] += h
        xm[:, j] -= h
        np.testing.assert_allclose(jac[:, :, j], (res(xp) - res(xm)) / (2 * h),
                                   rtol=1e-5, atol=1e-4)


def _tree_case(stage: str) -> tuple[np.ndarray, tuple]:
    """A real-tree state (w, θ, q) and the residual's other arguments: the pivot frictions
    sticking ("elastic"), sliding, or the stem slack; the grasp slipping on most picks."""
    from pedloc.simulate.tree import TreeState, residual_tree

    rng = np.random.default_rng(7)
    n = 8
    plant, grasp = _tree_plant(rng, n)
    anchor = plant.anchor0_w + [0.0, 0.0, -0.03]
    acc = rng.normal(size=(n, 3))
    w = rng.normal(size=(n, 3)) * 0.02
    th = rng.normal(size=(n, 3)) * 0.2
    q = plant.tree_w + rng.normal(size=(n, 3)) * 0.005
    slip = rng.normal(size=(n, 3)) * 0.005
    if stage == "slack":
        p0 = anchor + w + rotate(th, plant.attach_offset_w)[0]
        d0 = q - p0
        q = p0 + d0 / np.linalg.norm(d0, axis=1, keepdims=True) * (
            plant.stem_rest_m * np.linspace(0.6, 0.95, n))[:, None]
    # accumulated slip mid-plateau on some picks, mid-rise on others
    alpha = np.where(np.arange(n) % 2 == 0, 0.013, 0.0185)
    assert plant.tree is not None
    d = q - anchor - w - rotate(th, plant.attach_offset_w)[0]
    e = d / np.linalg.norm(d, axis=1, keepdims=True)
    phi_n = np.cross(plant.tree.stem_dir0_w, e)
    phi_c = np.cross(rotate(th, plant.tree.stem_dir0_w)[0], e)
    # sticking: the friction's spring stretched by a fifth of its strength; sliding: by 3x
    gap = (3.0 if stage == "sliding" else 0.2) * 0.005 / 5.0
    state = TreeState(slider=np.zeros(n), node_slip=phi_n - gap, cavity_slip=phi_c + gap)
    args = (anchor, acc, slip, alpha, plant, grasp, state)
    _, _, pieces = residual_tree(w, th, q, *args)
    moved = np.abs(pieces["node_slip"] - state.node_slip).max(axis=1) > 0
    assert moved.all() if stage == "sliding" else not moved.any()
    assert (pieces["dgamma"] > 0).sum() >= n // 2          # the grasp slips on most picks
    return np.concatenate([w, th, q], axis=1), args


@pytest.mark.parametrize("stage", ["elastic", "sliding", "slack"])
def test_tree_jacobian_matches_finite_differences(stage: str) -> None:
    """With end moments (bending and friction, sticking or sliding), an anisotropic branch
    holding the node and a stick-slip grasp (on a plateau or re-sticking), Newton's 9x9
    Jacobian is the exact derivative of the residual; also with the stem slack, where the
    moments fade as the fruit nears the node."""
    x, args = _tree_case(stage)
    _assert_tree_jacobian(x, args, h=1e-8)


@pytest.mark.parametrize("stage", ["elastic", "sliding", "slack"])
def test_tree_equilibrium_in_plain_floats_is_the_array_form(stage: str) -> None:
    """The pick-by-pick float evaluation (used for the last few picks of a step) gives the
    array form's residual, Jacobian and commit pieces, also with the stem's friction
    sticking or sliding and with rigid grasp and branch rows."""
    from dataclasses import replace

    from pedloc.simulate.grasp import Grasp, grasp_yield_at_start
    from pedloc.simulate.tree import TreeConsts, tree_eval_arrays
    from pedloc.simulate.tree_float import tree_eval_rows

    x, (anchor, acc, slip, alpha, plant, grasp, state) = _tree_case(stage)
    n = x.shape[0]
    # the stem's friction on: sticking on rows 1-3, sliding (and moving its slider) on 4-6
    plant = replace(plant, stem_friction=np.where((np.arange(n) > 0) & (np.arange(n) < 7),
                                                  0.05, 0.0))
    d = x[:, 6:] - anchor - x[:, :3] - rotate(x[:, 3:6], plant.attach_offset_w)[0]
    ext = np.linalg.norm(d, axis=1) - plant.stem_rest_m
    slider = np.where(np.arange(n) < 4, ext - 0.5 * 0.05 / 20000.0, ext - 0.002)
    state = replace(state, slider=slider)
    rigid_t, rigid_r = np.arange(n) == 7, np.arange(n) == 6
    grasp = Grasp(kt=np.where(rigid_t, 1.0, grasp.kt), kr=np.where(rigid_r, 1.0, grasp.kr),
                  fy=np.where(rigid_t, np.inf, grasp.fy), h=grasp.h, sigma0=grasp.sigma0,
                   rigid_t=rigid_t, rigid_r=rigid_r)
    c = TreeConsts.of(plant, grasp)
    y0 = grasp_yield_at_start(c, alpha, c.slide, c.step)
    w, th, q = x[:, :3], x[:, 3:6], x[:, 6:]
    r_a, jac_a, pieces_a = tree_eval_arrays(w, th, q, anchor, acc, slip, alpha, c, state, y0)
    r_f, jac_f, pieces_f = tree_eval_rows(w, th, q, anchor, acc, slip, alpha, c, state, y0)
    if stage != "slack":
        moved = pieces_a["slider"] != slider
        assert not moved[:4].any()
        assert moved[4:7].all()
    np.testing.assert_allclose(r_f, r_a, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(jac_f, jac_a, rtol=1e-10, atol=1e-9)
    assert pieces_f.keys() == pieces_a.keys()
    for key, value in pieces_a.items():
        np.testing.assert_allclose(pieces_f[key], value, rtol=1e-10, atol=1e-15, err_msg=key)


def test_tree_terms_off_reproduce_the_series_spring() -> None:
    """The 9-unknown equilibrium with no moments, no stick-slip and an isotropic branch is
    the stem and branch in series: same force as the 6-unknown residual at the solved node."""
    from dataclasses import replace

    from pedloc.simulate.physics import TreeTerms
    from pedloc.simulate.tree import TreeState, residual_tree

    rng = np.random.default_rng(2)
    n = 5
    plant, grasp = _plant(rng, n)
    z = np.zeros(n)
    tree = TreeTerms(stem_dir0_w=np.tile([0.0, 0.0, 1.0], (n, 1)),
                     branch_matrix=plant.branch_stiffness[:, None, None] * np.eye(3),
                     branch_rigid=np.zeros(n, bool), node_bending=z, cavity_bending=z,
                     node_friction=z, cavity_friction=z, pivot_stick=np.full(n, 5.0),
                     stick_slip_slide=z, stick_slip_step=z)
    gen = replace(plant, tree=tree)
    anchor = plant.anchor0_w + [0.0, 0.0, -0.03]
    w = rng.normal(size=(n, 3)) * 0.01
    th = rng.normal(size=(n, 3)) * 0.1
    slip, alpha, acc = np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3))
    r6, _, force6, *_ = residual(w, th, anchor, acc, slip, alpha, plant, grasp,
                                 plant.series_stiffness)
    q = plant.tree_w - force6 / plant.branch_stiffness[:, None]    # the series node
    state = TreeState(slider=z, node_slip=np.zeros((n, 3)), cavity_slip=np.zeros((n, 3)))
    r9, *_ = residual_tree(w, th, q, anchor, acc, slip, alpha, gen, grasp, state)
    np.testing.assert_allclose(r9[:, :6], r6, atol=1e-10)
    np.testing.assert_allclose(r9[:, 6:], 0.0, atol=1e-10)
