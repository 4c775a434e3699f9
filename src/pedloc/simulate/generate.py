"""Simulate a proxy-orchard dataset: draw picks, solve the physics, record the sensor.

:func:`simulate_picks` returns the dataset in memory (:class:`SimResult`);
:func:`simulate_dataset` also writes it (``writer.write_dataset``).

Like the paper's dataset ("a 5 N tensioning force was achieved"), every recording reaches
the tension threshold within the pull — judged on the recorded force, tared on the still
hand: a pick that does not (its pull first slackens the stem too long, a failing grasp
slips too far, or the pull ends right at the threshold and noise keeps the recording
under it) is drawn again from a fresh stream, and ``truth.csv`` counts its ``attempt``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .._typing import Array
from ..errors import ConfigError
from ..frames import matrix_to_quat, quat_to_matrix, skew
from .equilibrium import simulate_batch
from .params import SimParams
from .physics import PlantBatch, PullProfile, Trace, TreeTerms, sensor_wrench
from .result import NominalModel, Outcome, PickState, PickTruth, SimPick, SimResult
from .sampling import DatasetDraw, PickDraw, draw_dataset, draw_pick

__all__ = ["simulate_dataset", "simulate_picks"]

#: Redraws allowed per pick before giving up.
_MAX_ATTEMPTS = 50


def _vec(v: Array) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _tree_terms(draws: Sequence[PickDraw]) -> TreeTerms | None:
    """The real-tree terms of a batch, or none when no pick needs them."""
    def col(name: str) -> Array:
        return np.array([getattr(d, name) for d in draws], dtype=float)

    if not any(d.node_bending > 0 or d.node_friction > 0 or d.cavity_bending > 0
               or d.cavity_friction > 0 or d.branch_across > 0 or d.stick_slip_slide > 0
               for d in draws):
        return None
    return TreeTerms(
        stem_dir0_w=col("stem_dir0_w"),
        branch_matrix=np.array([d.branch_matrix_w for d in draws]),
        branch_rigid=np.array([d.branch_across == 0 and np.isinf(d.branch_stiffness)
                               for d in draws]),
        node_bending=col("node_bending"), cavity_bending=col("cavity_bending"),
        node_friction=col("node_friction"), cavity_friction=col("cavity_friction"),
        pivot_stick=col("pivot_stick"), stick_slip_slide=col("stick_slip_slide"),
        stick_slip_step=col("stick_slip_step"),
    )


def _stack(draws: Sequence[PickDraw]) -> tuple[PlantBatch, PullProfile, Array]:
    def col(name: str) -> Array:
        return np.array([getattr(d, name) for d in draws], dtype=float)

    plant = PlantBatch(
        tree_w=col("tree_w"),
        stem_stiffness=col("stiffness"),
        branch_stiffness=col("branch_stiffness"),
        stem_rest_m=col("stem_rest_m"),
        attach_offset_w=col("attach_offset_w"),
        fruit_mass_kg=col("fruit_mass"),
        gripper_mass_kg=col("gripper_mass"),
        grasp_stiffness=col("grasp_stiffness"),
        grasp_rot_stiffness=col("grasp_rot_stiffness"),
        slip_threshold=col("slip_threshold"),
        slip_hardening=col("slip_hardening"),
        stem_friction=col("stem_friction"),
        stem_friction_stiffness=col("stem_friction_stiffness"),
        anchor0_w=col("anchor0_w"),
        tree=_tree_terms(draws),
    )
    profile = PullProfile(
        start_s=col("pull_start_s"),
        ramp_s=col("ramp_s"),
        speed_m_s=col("speed_m_s"),
        direction_w=col("pull_dir_w"),
    )
    return plant, profile, col("post_threshold_s")


def _angle_deg(a: Array, b: Array) -> float:
    """The angle between two vectors, degrees (0 when either is zero)."""
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na == 0 or nb == 0:
        return 0.0
    return float(np.degrees(np.arccos(np.clip(a @ b / (na * nb), -1.0, 1.0))))


def _record(
    draw: PickDraw, trial: str, row: int, trace: Trace, n: int, thr: int,
    profile: PullProfile, dt: float, dataset: DatasetDraw | None = None,
) -> SimPick:
    """Build one pick's recording from its slice of the batch trace."""
    time_s: Array = np.arange(n, dtype=float) * dt
    prof = PullProfile(start_s=profile.start_s[row:row + 1], ramp_s=profile.ramp_s[row:row + 1],
                       speed_m_s=profile.speed_m_s[row:row + 1],
                       direction_w=profile.direction_w[row:row + 1])
    s, _, a = prof.along(time_s[:, None])
    s, a = s[:, 0], a[:, 0]
    pull = draw.pull_dir_w
    rot = draw.sensor2world_rot
    sensor_pos = draw.sensor0_w + s[:, None] * pull
    acc = a[:, None] * pull
    fruit = trace.fruit_w[row, :n]
    attach = trace.attach_w[row, :n]
    force = trace.stem_force_w[row, :n]
    com_w = sensor_pos + rot @ draw.gripper_com_s
    force_clean, torque_clean = sensor_wrench(
        rot, sensor_pos, attach_w=attach, stem_force_w=force, fruit_w=fruit,
        fruit_mass_kg=draw.fruit_mass, gripper_com_w=com_w, gripper_mass_kg=draw.gripper_mass,
        acc_w=acc,
        stem_moment_w=None if trace.stem_moment_w is None else trace.stem_moment_w[row, :n])
    if trace.node_w is None:
        branch_point = draw.tree_w - force / draw.branch_stiffness
    else:
        branch_point = trace.node_w[row, :n].copy()
    force_true, torque_true = force_clean, torque_clean
    if dataset is not None and np.any(dataset.sensor_matrix != np.eye(6)):
        # the sensor's calibration error: W_recorded = M W_true
        mixed = np.column_stack([force_clean, torque_clean]) @ dataset.sensor_matrix.T
        force_clean, torque_clean = mixed[:, :3], mixed[:, 3:]

    rng = np.random.default_rng(draw.noise_seed)
    f_noise = draw.force_noise * rng.standard_normal((n, 3))
    t_noise = draw.torque_noise * rng.standard_normal((n, 3))
    jitter = draw.stamp_jitter_sigma * np.clip(rng.standard_normal(n), -4.0, 4.0)
    force_s = force_clean + draw.force_bias_s + time_s[:, None] * draw.force_drift_s + f_noise
    torque_s = (torque_clean + draw.torque_bias_s + time_s[:, None] * draw.torque_drift_s
                + t_noise)
    stamps = time_s + jitter
    stamps = stamps - stamps[0]
    quat = np.broadcast_to(matrix_to_quat(rot), (n, 4)).copy()

    start = int(np.searchsorted(time_s, draw.pull_start_s, side="right")) - 1
    shift = trace.deflection_w[row, thr] - trace.deflection_w[row, 0]
    slip = trace.slip_w[row, thr]
    probe = draw.tree_w + draw.probe_noise_w
    truth = PickTruth(
        trial=trial, outcome=draw.outcome, attempt=draw.attempt,
        r_o_w=_vec(draw.tree_w), probe_w=_vec(probe),
        stiffness_n_m=draw.stiffness, rest_length_m=draw.rest_length,
        fruit0_w=_vec(draw.fruit0_w), pull_dir_w=_vec(pull),
        pull_speed_m_s=draw.speed_m_s, ramp_s=draw.ramp_s, pull_start_s=draw.pull_start_s,
        target_time_s=draw.target_time_s, nominal_travel_m=draw.nominal_travel_m,
        post_threshold_s=draw.post_threshold_s,
        threshold_time_s=float(time_s[thr]),
        time_to_threshold_s=float(time_s[thr] - draw.pull_start_s),
        window_samples=thr - start + 1, n_samples=n,
        travel_at_threshold_m=float(s[thr]),
        fruit_shift_at_threshold_m=float(np.linalg.norm(shift)),
        slip_at_threshold_m=float(np.linalg.norm(slip)),
        fruit_rotation_at_threshold_rad=float(np.linalg.norm(trace.rotation_w[row, thr])),
        branch_shift_at_threshold_m=float(np.linalg.norm(draw.tree_w - branch_point[thr])),
        stem_angle_deg=draw.stem_angle_deg, stem_azimuth_deg=draw.stem_azimuth_deg,
        stem_dir_w=_vec(draw.stem_dir_w),
        palm_elevation_deg=draw.palm_elevation_deg, palm_azimuth_deg=draw.palm_azimuth_deg,
        palm_roll_deg=draw.palm_roll_deg, palm_normal_w=_vec(draw.palm_normal_w),
        pull_stem_cosine=draw.pull_stem_cosine,
        fruit_radius_m=draw.fruit_radius, fruit_mass_kg=draw.fruit_mass,
        fruit_offset_s=_vec(draw.fruit_offset_s),
        gripper_mass_kg=draw.gripper_mass, gripper_com_s=_vec(draw.gripper_com_s),
        grasp_stiffness_n_m=draw.grasp_stiffness,
        grasp_rot_stiffness_nm_rad=draw.grasp_rot_stiffness,
        slip_threshold_n=draw.slip_threshold, slip_hardening_n_m=draw.slip_hardening,
        branch_stiffness_n_m=draw.branch_stiffness, stem_friction_n=draw.stem_friction,
        series_stiffness_n_m=float(draw.stiffness / (1 + draw.stiffness
                                                     / draw.branch_stiffness)),
        stem_at_surface=draw.stem_at_surface, attach_offset_w=_vec(draw.attach_offset_w),
        force_noise_n=draw.force_noise, torque_noise_nm=draw.torque_noise,
        force_bias_s=_vec(draw.force_bias_s), torque_bias_s=_vec(draw.torque_bias_s),
        force_drift_s=_vec(draw.force_drift_s), torque_drift_s=_vec(draw.torque_drift_s),
        stamp_jitter_sigma_s=draw.stamp_jitter_sigma,
        newton_max_residual=float(trace.residual[row, :n].max()),
        cavity_angle_deg=draw.cavity_angle_deg, cavity_azimuth_deg=draw.cavity_azimuth_deg,
        stem_length_m=draw.stem_length, stem_rest_m=draw.stem_rest_m,
        node_bending_nm_rad=draw.node_bending, node_friction_nm=draw.node_friction,
        cavity_bending_nm_rad=draw.cavity_bending, cavity_friction_nm=draw.cavity_friction,
        branch_stiffness_across_n_m=draw.branch_across,
        branch_stiffness_along_n_m=draw.branch_along, branch_dir_w=_vec(draw.branch_dir_w),
        stick_slip_slide_m=draw.stick_slip_slide, stick_slip_step_n=draw.stick_slip_step,
        grasp_offset_s=_vec(draw.grasp_offset_s),
        fruit_in_sensor_true_s=_vec(draw.fruit_in_sensor_true),
        stem_force_angle_at_threshold_deg=_angle_deg(force[thr], branch_point[thr] - attach[thr]),
        cavity_moment_at_threshold_nm=(0.0 if trace.stem_moment_w is None else float(
            np.linalg.norm(trace.stem_moment_w[row, thr]))),
    )
    state = PickState(
        time_s=time_s, hand_acc_w=acc, fruit_w=fruit.copy(), attach_w=attach.copy(),
        stem_force_w=force.copy(), branch_point_w=branch_point, gripper_com_w=com_w,
        rotation_w=trace.rotation_w[row, :n].copy(), slip_w=trace.slip_w[row, :n].copy(),
        deflection_w=trace.deflection_w[row, :n].copy(),
        force_clean_s=force_true, torque_clean_s=torque_true,
    )
    return SimPick(
        trial=trial, outcome=draw.outcome, stamps_s=stamps, force_s=force_s, torque_s=torque_s,
        sensor2world_pos=sensor_pos, sensor2world_quat=quat, probe_w=probe,
        truth=truth, state=state,
    )


def _with_pose_noise(sim: SimPick, draw: PickDraw, sigma_m: float, sigma_rad: float) -> SimPick:
    """`sim` with white noise on every recorded pose: σ `sigma_m` per axis on the
    position, and a rotation by a vector of σ `sigma_rad` per axis (in {W}) on the
    orientation.

    The draw comes from a stream of its own, a child of the sensor stream that nothing
    else uses, taken after everything else: with the noise off, nothing is drawn, and
    with it on, every other draw of the pick stays as it was.
    """
    if sigma_m == 0.0 and sigma_rad == 0.0:
        return sim
    ss = np.random.SeedSequence(draw.noise_seed.entropy,
                                spawn_key=(*draw.noise_seed.spawn_key, 0))
    rng = np.random.default_rng(ss)
    n = sim.stamps_s.shape[0]
    pos = sim.sensor2world_pos + sigma_m * rng.standard_normal((n, 3))
    quat = sim.sensor2world_quat
    if sigma_rad > 0.0:
        vec = sigma_rad * rng.standard_normal((n, 3))
        angle = np.linalg.norm(vec, axis=1)[:, None, None]
        k = skew(vec / np.maximum(angle[:, :, 0], 1e-300))            # (n, 3, 3), unit axis
        turn = np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)   # Rodrigues
        quat = matrix_to_quat(turn @ quat_to_matrix(quat))
    return replace(sim, sensor2world_pos=pos, sensor2world_quat=quat)


def _recorded_reaches(sim: SimPick, threshold_n: float, tare_s: float = 0.2) -> bool:
    """Whether the recording itself shows the threshold: the force tared on the still hand
    (its last ``tare_s`` before the pull) reaches `threshold_n` after the pull's start.

    The paper kept the picks in which "a 5 N tensioning force was achieved"; noise, drift
    and a pull that ends right at the threshold can leave the recording short of it.
    """
    t = sim.state.time_s
    start = sim.truth.pull_start_s
    still = (t <= start) & (t >= start - tare_s)
    if not still.any():
        return False
    tared = sim.force_s[t > start] - sim.force_s[still].mean(axis=0)
    return bool((np.einsum("ij,ij->i", tared, tared) >= threshold_n**2).any())


def simulate_picks(
    *,
    n_success: int = 70,
    n_failed: int = 35,
    seed: int = 0,
    ideal: bool = False,
    params: SimParams | None = None,
    progress: bool = True,
) -> SimResult:
    """Simulate picks on the proxy orchard, in memory.

    Parameters
    ----------
    n_success, n_failed : int
        Held and failed grasps (the paper: 70 and 35).
    seed : int
        Non-negative; the same seed gives the same dataset bit for bit on one platform.
    ideal : bool
        Turn every violation of the paper's model off (:meth:`SimParams.idealised`).
    params : SimParams, optional
        The physics; the documented defaults when omitted.
    progress : bool
        Show a progress bar (on a terminal, once it takes more than half a second).

    Returns
    -------
    SimResult
        Picks named ``pick_001`` ... in a seeded, shuffled order of outcomes.

    Raises
    ------
    ConfigError
        For negative counts or seed, or when picks keep missing the threshold.
    """
    for name, value in (("--success", n_success), ("--failed", n_failed), ("--seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise ConfigError(f"{name}: expected a non-negative integer, found {value!r}")
    if n_success + n_failed == 0:
        raise ConfigError("--success, --failed: nothing to simulate (both are 0)")
    params = SimParams() if params is None else params
    if ideal:
        params = params.idealised()
    start_time = time.perf_counter()
    dt = 1.0 / params.sample_rate_hz
    wanted: list[tuple[Outcome, int]] = ([("success", i) for i in range(n_success)]
                                         + [("failed", i) for i in range(n_failed)])
    order = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,))).permutation(
        len(wanted))
    width = max(3, len(str(len(wanted))))
    names = {wanted[int(j)]: f"pick_{k + 1:0{width}d}" for k, j in enumerate(order)}
    attempts = dict.fromkeys(wanted, 0)
    accepted: dict[tuple[Outcome, int], SimPick] = {}
    redraws = 0
    # Counts recordings simulated (redraws add to the total); shown on a terminal only,
    # once the run takes longer than half a second.
    bar = tqdm(total=len(wanted), unit="pick", desc="simulate", delay=0.5, leave=False,
               disable=not (progress and sys.stderr.isatty()))
    try:
        pending = list(wanted)
        dataset = draw_dataset(seed, params)
        while pending:
            draws = [draw_pick(seed, o, i, attempts[(o, i)], params, dataset)
                     for o, i in pending]
            plant, profile, post = _stack(draws)
            trace, n_samples, thr = simulate_batch(
                plant, profile, dt_s=dt, threshold_n=params.tension_threshold_n,
                pull_distance_m=params.pull_distance_m, post_threshold_s=post,
                on_finished=bar.update)
            retry = []
            for row, key in enumerate(pending):
                sim = None
                if thr[row] >= 0:
                    sim = _record(draws[row], names[key], row, trace, int(n_samples[row]),
                                  int(thr[row]), profile, dt, dataset)
                if sim is not None and _recorded_reaches(sim, params.tension_threshold_n):
                    accepted[key] = _with_pose_noise(sim, draws[row], params.pose_noise_m,
                                                     params.orientation_noise_rad)
                    continue
                attempts[key] += 1
                redraws += 1
                if attempts[key] >= _MAX_ATTEMPTS:
                    raise ConfigError(
                        f"{_MAX_ATTEMPTS} draws of {key[0]} pick {key[1]} in a row never "
                        f"reached {params.tension_threshold_n:g} N within "
                        f"{params.pull_distance_m:g} m: check the grasp, slip and pull "
                        f"parameters")
                retry.append(key)
            if retry:
                bar.total += len(retry)
                bar.refresh()
            pending = retry
    finally:
        bar.close()
    picks = [accepted[wanted[int(j)]] for j in order]
    return SimResult(
        picks=tuple(picks), nominal=NominalModel.from_params(params), params=params,
        seed=int(seed), ideal=bool(ideal), elapsed_s=time.perf_counter() - start_time,
        redraws=redraws, sensor_matrix=dataset.sensor_matrix,
        grasp_offset_s=_vec(dataset.grasp_offset_s),
    )


def simulate_dataset(
    out_dir: str | Path,
    *,
    n_success: int = 70,
    n_failed: int = 35,
    seed: int = 0,
    ideal: bool = False,
    params: SimParams | None = None,
    progress: bool = True,
    overwrite: bool = False,
    formats: Sequence[str] = ("csv",),
    pose_every: int = 1,
) -> SimResult:
    """Simulate picks and write them as a dataset in SPEC.md's format.

    Writes ``dataset.toml``, ``trials.csv``, ``picks/<trial>.csv``, ``truth.csv`` and
    ``simulation.toml`` (the parameters and seed) atomically: into a temporary sibling
    folder renamed into place, so an error leaves nothing half-written.

    Parameters
    ----------
    out_dir : path
        The dataset folder to create.
    n_success, n_failed, seed, ideal, params, progress
        As :func:`simulate_picks`.
    overwrite : bool
        Replace `out_dir` if it exists (otherwise that is an error).
    formats : sequence of str
        Recording forms cycled over the picks (:data:`pedloc.simulate.formats.FORMATS`):
        pose-form CSV by default; joint CSV, ROS 2 bags (sqlite3, mcap) and ROS 1 bags
        with TransformStamped, PoseStamped, /tf or JointState poses.
    pose_every : int
        In bags, record the pose stream at every k-th wrench sample (readers interpolate).

    Returns
    -------
    SimResult

    Raises
    ------
    ConfigError
        Bad parameters, or `out_dir` exists and `overwrite` is false.
    """
    from .formats import expand_formats
    from .writer import check_target, write_dataset

    forms = expand_formats(formats)
    if pose_every < 1:
        raise ConfigError(f"--pose-every: expected a positive integer, found {pose_every}")
    check_target(Path(out_dir), overwrite=overwrite)
    result = simulate_picks(n_success=n_success, n_failed=n_failed, seed=seed, ideal=ideal,
                            params=params, progress=progress)
    write_dataset(result, out_dir, overwrite=overwrite, formats=forms, pose_every=pose_every)
    return result
