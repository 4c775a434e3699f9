"""Drawing one pick's parameters from :class:`~pedloc.simulate.params.SimParams`.

Each pick has its own random streams, derived from the dataset seed, the outcome, the
pick's index within its outcome and the attempt (a pick that does not reach the threshold
within the pull is drawn again): ``SeedSequence(seed, spawn_key=(outcome, index,
attempt))``, spawned into four children — plant, fruit, grasp and protocol; the palm
direction (rejection-sampled, so its consumption varies); the sensor (constants, then
the noise arrays once the recording's length is known); and the real-tree effects
(stem exit, stem length, end moments, anisotropic branch, stick-slip), a stream of their
own so that the first three draw what they always drew. Every draw is made whether or
not its spread is zero, so turning one violation on or off leaves the others' values
alone. What a dataset shares (the sensor's calibration matrix, the systematic grasp
offset) comes from ``SeedSequence(seed, spawn_key=(3,))`` (:func:`draw_dataset`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from .._typing import Array
from ..errors import ConfigError
from .params import Range, SimParams
from .physics import GRAVITY_W, nominal_pull_to_threshold
from .stem_angles import stem_angles_from_vertical_deg

__all__ = ["OUTCOME_CODES", "DatasetDraw", "PickDraw", "draw_dataset", "draw_pick", "pick_seed"]

Outcome = Literal["success", "failed"]

#: Spawn-key codes of the outcomes.
OUTCOME_CODES: dict[str, int] = {"success": 1, "failed": 2}
#: Spawn-key code of the dataset-level stream (0 is the outcome order's).
DATASET_CODE = 3
_MAX_DIRECTION_DRAWS = 10_000
_STEM_ANGLES_DEG = stem_angles_from_vertical_deg()


def pick_seed(seed: int, outcome: Outcome, index: int, attempt: int) -> np.random.SeedSequence:
    """The seed sequence of one pick's attempt."""
    return np.random.SeedSequence(seed, spawn_key=(OUTCOME_CODES[outcome], index, attempt))


def _uniform(rng: np.random.Generator, rng_range: Range) -> float:
    lo, hi = rng_range
    u = float(rng.random())
    return float(lo) if lo == hi else float(lo + (hi - lo) * u)


@dataclass(frozen=True)
class PickDraw:
    """One pick's drawn parameters and the rest pose they imply (SI units, {W}).

    Attributes
    ----------
    outcome : {"success", "failed"}
    index, attempt : int
    tree_w : ndarray, shape (3,)
        r_O, unloaded.
    stem_angle_deg, stem_azimuth_deg : float
    stem_dir_w : ndarray, shape (3,)
        From the fruit towards r_O.
    stiffness, rest_length : float
        True k (N/m) and l (m, r_O to the fruit centre at rest).
    fruit_radius, fruit_mass : float
    fruit_offset_s : ndarray, shape (3,)
        True fruit centre in {S} minus the nominal one.
    gripper_mass : float
    gripper_com_s : ndarray, shape (3,)
    grasp_stiffness, grasp_rot_stiffness, slip_threshold, slip_hardening : float
    branch_stiffness : float
    stem_friction, stem_friction_stiffness : float
        Coulomb friction along the stem (N) and its stick stiffness (N/m).
    stem_at_surface : bool
    pull_start_s, target_time_s, ramp_s, speed_m_s, post_threshold_s : float
    nominal_travel_m : float
        Hand travel at which the nominal model reaches the threshold.
    palm_elevation_deg, palm_azimuth_deg, palm_roll_deg : float
    sensor2world_rot : ndarray, shape (3, 3)
        The hand's orientation (constant during the pull); its z column is the palm normal.
    force_noise, torque_noise : float
    force_bias_s, torque_bias_s, force_drift_s, torque_drift_s, probe_noise_w : ndarray (3,)
    stamp_jitter_sigma : float
    noise_seed : numpy.random.SeedSequence
        The sensor stream's seed, for the noise arrays drawn after the simulation.
    fruit_in_sensor_nominal : ndarray, shape (3,)
    cavity_angle_deg, cavity_azimuth_deg : float
        The stem's exit point on the fruit: its angle from the centre-r_O line and the
        azimuth of that tilt about the line.
    stem_length : float
        The drawn stem length, exit point to r_O (0: not drawn, l as before), m.
    node_bending, node_friction, cavity_bending, cavity_friction : float
        Moments at the stem's ends: N m/rad and N m.
    pivot_stick : float
        Stick stiffness of the pivot frictions, N m/rad.
    branch_across, branch_along : float
        Anisotropic branch stiffnesses (0: the isotropic ``branch_stiffness``), N/m.
    branch_dir_w : ndarray, shape (3,)
        The branch's axis (fixed end towards the node).
    stick_slip_slide, stick_slip_step : float
        Slide per plateau (m) and load gained per re-stick (N) (0: no stick-slip).
    grasp_offset_s : ndarray, shape (3,)
        The dataset's systematic fruit-centre offset in {S}, m.
    seat_offset : float
        A failed grasp's fruit held out at the fingertips: its centre this far beyond the
        seated one along z_S, m (0: seated against the palm; always 0 for held grasps).
    """

    outcome: Outcome
    index: int
    attempt: int
    tree_w: Array
    stem_angle_deg: float
    stem_azimuth_deg: float
    stem_dir_w: Array
    stiffness: float
    rest_length: float
    fruit_radius: float
    fruit_mass: float
    fruit_offset_s: Array
    gripper_mass: float
    gripper_com_s: Array
    grasp_stiffness: float
    grasp_rot_stiffness: float
    slip_threshold: float
    slip_hardening: float
    branch_stiffness: float
    stem_friction: float
    stem_friction_stiffness: float
    stem_at_surface: bool
    pull_start_s: float
    target_time_s: float
    ramp_s: float
    speed_m_s: float
    post_threshold_s: float
    nominal_travel_m: float
    palm_elevation_deg: float
    palm_azimuth_deg: float
    palm_roll_deg: float
    sensor2world_rot: Array
    force_noise: float
    torque_noise: float
    force_bias_s: Array
    torque_bias_s: Array
    force_drift_s: Array
    torque_drift_s: Array
    probe_noise_w: Array
    stamp_jitter_sigma: float
    noise_seed: np.random.SeedSequence
    fruit_in_sensor_nominal: Array
    cavity_angle_deg: float = 0.0
    cavity_azimuth_deg: float = 0.0
    stem_length: float = 0.0
    node_bending: float = 0.0
    node_friction: float = 0.0
    cavity_bending: float = 0.0
    cavity_friction: float = 0.0
    pivot_stick: float = 5.0
    branch_across: float = 0.0
    branch_along: float = 0.0
    branch_dir_w: Array = field(default_factory=lambda: np.zeros(3))
    stick_slip_slide: float = 0.0
    stick_slip_step: float = 0.0
    grasp_offset_s: Array = field(default_factory=lambda: np.zeros(3))
    seat_offset: float = 0.0

    @property
    def exit_offset(self) -> bool:
        """Whether the stem's exit point or length differ from the centre-line model."""
        return self.cavity_angle_deg != 0.0 or self.stem_length > 0.0

    @property
    def palm_normal_w(self) -> Array:
        """z_S in {W}."""
        return np.asarray(self.sensor2world_rot[:, 2])

    @property
    def pull_dir_w(self) -> Array:
        """The direction the hand moves in, -z_S."""
        return -self.palm_normal_w

    @property
    def fruit_in_sensor_true(self) -> Array:
        """Where the fruit centre sits in {S} with the grasp unloaded (the grasp anchor), m."""
        centre = self.fruit_in_sensor_nominal + self.fruit_offset_s + self.grasp_offset_s
        if self.seat_offset != 0.0:
            centre = centre + np.array([0.0, 0.0, self.seat_offset])
        return np.asarray(centre)

    @property
    def fruit0_w(self) -> Array:
        """The fruit centre at rest, r_O - l u, m."""
        return np.asarray(self.tree_w - self.rest_length * self.stem_dir_w)

    @property
    def attach_offset_w(self) -> Array:
        """Fruit centre to the stem's fruit-side end at rest: the surface point facing r_O."""
        if not self.stem_at_surface:
            return np.zeros(3)
        if self.cavity_angle_deg == 0.0:
            return np.asarray(self.fruit_radius * self.stem_dir_w)
        psi, az = math.radians(self.cavity_angle_deg), math.radians(self.cavity_azimuth_deg)
        e1, e2 = _perpendiculars(self.stem_dir_w)
        tilt = math.cos(az) * e1 + math.sin(az) * e2
        return np.asarray(self.fruit_radius * (math.cos(psi) * self.stem_dir_w
                                               + math.sin(psi) * tilt))

    @property
    def stem_rest_m(self) -> float:
        """The spring's rest length from r_O to its fruit-side end, m."""
        if not self.exit_offset:
            return self.rest_length - (self.fruit_radius if self.stem_at_surface else 0.0)
        return float(np.linalg.norm(self.fruit0_w + self.attach_offset_w - self.tree_w))

    @property
    def stem_dir0_w(self) -> Array:
        """The stem's direction at rest, its fruit-side end towards r_O."""
        d = self.tree_w - self.fruit0_w - self.attach_offset_w
        return np.asarray(d / np.linalg.norm(d))

    @property
    def branch_matrix_w(self) -> Array:
        """The branch's stiffness at r_O, N/m, (3, 3): anisotropic (soft across its axis) or
        isotropic (``inf`` entries: rigid)."""
        if self.branch_across > 0:
            b = self.branch_dir_w
            bb = np.outer(b, b)
            return np.asarray(self.branch_across * (np.eye(3) - bb) + self.branch_along * bb)
        return np.diag(np.full(3, self.branch_stiffness))

    @property
    def settled_deflection_w(self) -> Array:
        """The grasp's sag under the fruit's weight at rest, m."""
        if math.isinf(self.grasp_stiffness):
            return np.zeros(3)
        return np.asarray(self.fruit_mass * GRAVITY_W / self.grasp_stiffness)

    @property
    def anchor0_w(self) -> Array:
        """The grasp anchor at rest (fruit centre minus its sag), m."""
        return np.asarray(self.fruit0_w - self.settled_deflection_w)

    @property
    def sensor0_w(self) -> Array:
        """{S}'s origin at rest, m."""
        return np.asarray(self.anchor0_w - self.sensor2world_rot @ self.fruit_in_sensor_true)

    @property
    def pull_stem_cosine(self) -> float:
        """cos(palm normal, stem direction); negative: the pull first slackens the stem."""
        return float(self.palm_normal_w @ self.stem_dir_w)


def _perpendiculars(u: Array) -> tuple[Array, Array]:
    """Two unit vectors completing the unit `u` to a right-handed frame."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


@dataclass(frozen=True)
class DatasetDraw:
    """What every pick of a dataset shares.

    Attributes
    ----------
    sensor_matrix : ndarray, shape (6, 6)
        The sensor's true calibration error M: ``W_recorded = M W_true`` with ``W = (F, τ)``
        in N and N m (identity: exactly calibrated).
    grasp_offset_s : ndarray, shape (3,)
        The systematic offset of the fruit centre in {S} from ``fruit_in_sensor``, m.
    """

    sensor_matrix: Array
    grasp_offset_s: Array


def draw_dataset(seed: int, params: SimParams) -> DatasetDraw:
    """Draw the dataset-level effects (always the same numbers of draws)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(DATASET_CODE,)))
    matrix = np.eye(6) + params.sensor_crosstalk * rng.standard_normal((6, 6))
    direction = rng.standard_normal(3)
    direction /= np.linalg.norm(direction)
    return DatasetDraw(sensor_matrix=matrix, grasp_offset_s=params.grasp_offset_m * direction)


def _palm_rotation(elevation: float, azimuth: float, roll: float) -> Array:
    """{S}'s orientation with z_S at (elevation, azimuth) and `roll` about it (radians).

    ``R = Rz(azimuth) Ry(pi/2 - elevation) Rz(roll)``, so
    ``z_S = (cos e cos a, cos e sin a, sin e)``.
    """
    return np.asarray(
        Rotation.from_euler("ZYZ", [azimuth, math.pi / 2 - elevation, roll]).as_matrix())


def draw_pick(
    seed: int, outcome: Outcome, index: int, attempt: int, params: SimParams,
    dataset: DatasetDraw | None = None,
) -> PickDraw:
    """Draw one pick.

    Parameters
    ----------
    seed : int
        The dataset seed.
    outcome : {"success", "failed"}
        Selects the grasp's ranges.
    index : int
        The pick's index among its outcome.
    attempt : int
        0 for the first draw, then 1, 2, ... for redraws.
    params : SimParams
    dataset : DatasetDraw, optional
        The dataset-level draws (:func:`draw_dataset`); none when omitted.

    Returns
    -------
    PickDraw

    Raises
    ------
    ConfigError
        If no palm direction satisfies ``min_pull_stem_cosine`` within many draws.
    """
    ss_plant, ss_dir, ss_sensor, ss_tree = pick_seed(seed, outcome, index, attempt).spawn(4)
    rng = np.random.default_rng(ss_plant)
    p = params
    tree = np.array([_uniform(rng, p.tree_x_m), _uniform(rng, p.tree_y_m),
                     _uniform(rng, p.tree_z_m)])
    angle = float(_STEM_ANGLES_DEG[int(rng.integers(_STEM_ANGLES_DEG.size))])
    angle = abs(angle + p.stem_angle_jitter_deg * float(rng.standard_normal()))
    azimuth = 360.0 * float(rng.random())
    th, az = math.radians(angle), math.radians(azimuth)
    stem_dir = np.array([math.sin(th) * math.cos(az), math.sin(th) * math.sin(az), math.cos(th)])
    stiffness = p.nominal_stiffness_n_m * math.exp(p.stiffness_log_sigma
                                                   * float(rng.standard_normal()))
    radius = _uniform(rng, p.fruit_radius_m)
    rest = p.nominal_rest_length_m + p.rest_length_sigma_m * float(rng.standard_normal())
    if p.stem_at_surface:
        rest = max(rest, radius + 0.01)
    fruit_mass = _uniform(rng, p.fruit_mass_kg)
    offset = p.fruit_offset_sigma_m * rng.standard_normal(3)
    gripper_mass = _uniform(rng, p.gripper_mass_kg)
    com = np.empty(3)
    com[:2] = p.gripper_com_xy_sigma_m * rng.standard_normal(2)
    com[2] = _uniform(rng, p.gripper_com_z_m)
    if outcome == "success":
        kt = _uniform(rng, p.grasp_stiffness_success_n_m)
        kr = _uniform(rng, p.grasp_rot_stiffness_success_nm_rad)
        fy = _uniform(rng, p.slip_threshold_success_n)
    else:
        kt = _uniform(rng, p.grasp_stiffness_failed_n_m)
        kr = _uniform(rng, p.grasp_rot_stiffness_failed_nm_rad)
        fy = _uniform(rng, p.slip_threshold_failed_n)
    hardening = _uniform(rng, p.slip_hardening_n_m)
    branch = _uniform(rng, p.branch_stiffness_n_m)
    still = _uniform(rng, p.still_duration_s)
    lo_t, hi_t = p.time_to_threshold_range_s
    target = p.time_to_threshold_median_s * math.exp(p.time_to_threshold_log_sigma
                                                     * float(rng.standard_normal()))
    target = min(max(target, lo_t), hi_t)
    ramp = _uniform(rng, p.ramp_time_s)
    post = _uniform(rng, p.post_threshold_s)
    roll = math.radians(_uniform(rng, p.palm_roll_deg))
    friction = _uniform(rng, p.stem_friction_n)     # last: earlier draws stay as they were

    # Palm direction: uniform on the sphere's area within the elevation/azimuth ranges,
    # rejection-sampled against min_pull_stem_cosine.
    rng_dir = np.random.default_rng(ss_dir)
    sin_lo, sin_hi = (math.sin(math.radians(e)) for e in p.palm_elevation_deg)
    for _ in range(_MAX_DIRECTION_DRAWS):
        elevation = math.asin(sin_lo + (sin_hi - sin_lo) * float(rng_dir.random()))
        azim = math.radians(_uniform(rng_dir, p.palm_azimuth_deg))
        normal = np.array([math.cos(elevation) * math.cos(azim),
                           math.cos(elevation) * math.sin(azim), math.sin(elevation)])
        if float(normal @ stem_dir) >= p.min_pull_stem_cosine:
            break
    else:
        raise ConfigError(
            f"--min-pull-stem-cosine: no palm direction within --palm-elevation-deg "
            f"{p.palm_elevation_deg} and --palm-azimuth-deg {p.palm_azimuth_deg} has a cosine "
            f"of at least {p.min_pull_stem_cosine:g} with the stem")
    rot = _palm_rotation(elevation, azim, roll)

    # The pull's speed: the nominal model would reach the threshold at the target time.
    travel = float(nominal_pull_to_threshold(
        stem_dir[None], -rot[None, :, 2], rest_length_m=p.nominal_rest_length_m,
        stiffness_n_m=p.nominal_stiffness_n_m, threshold_n=p.tension_threshold_n)[0])
    speed = min(travel / (target - ramp / 2), p.max_pull_speed_m_s)
    if ramp > 0:
        ramp = max(ramp, math.pi * speed / (2 * p.max_acceleration_m_s2))

    # Real-tree effects, from their own stream.
    rng_t = np.random.default_rng(ss_tree)
    cavity = _uniform(rng_t, p.cavity_angle_deg)
    cavity_az = 360.0 * float(rng_t.random())
    stem_length = _uniform(rng_t, p.stem_length_m)
    node_b, node_f = _uniform(rng_t, p.node_bending_nm_rad), _uniform(rng_t, p.node_friction_nm)
    cav_b, cav_f = _uniform(rng_t, p.cavity_bending_nm_rad), _uniform(rng_t, p.cavity_friction_nm)
    across = _uniform(rng_t, p.branch_stiffness_across_n_m)
    along = _uniform(rng_t, p.branch_stiffness_along_n_m)
    b_el = math.radians(_uniform(rng_t, p.branch_elevation_deg))
    b_az = 2 * math.pi * float(rng_t.random())
    branch_dir = np.array([math.cos(b_el) * math.cos(b_az), math.cos(b_el) * math.sin(b_az),
                           math.sin(b_el)])
    slide = _uniform(rng_t, p.stick_slip_slide_m)
    step = _uniform(rng_t, p.stick_slip_step_n)
    true_k = _uniform(rng_t, p.stem_stiffness_n_m)
    seat = _uniform(rng_t, p.failed_seat_offset_m)
    if true_k > 0:
        stiffness = true_k
    if outcome == "success":
        slide = step = seat = 0.0
    if stem_length > 0:
        # l follows from the radius, the exit angle and the stem's length
        if p.stem_at_surface:
            psi = math.radians(cavity)
            stem_length = max(stem_length, radius * math.sin(psi) + 0.005)
            rest = (radius * math.cos(psi)
                    + math.sqrt(stem_length**2 - (radius * math.sin(psi))**2))
        else:
            rest = stem_length

    rng_s = np.random.default_rng(ss_sensor)
    force_noise = _uniform(rng_s, p.force_noise_n)
    torque_noise = _uniform(rng_s, p.torque_noise_nm)
    force_bias = p.force_bias_sigma_n * rng_s.standard_normal(3)
    torque_bias = p.torque_bias_sigma_nm * rng_s.standard_normal(3)
    force_drift = p.force_drift_sigma_n_s * rng_s.standard_normal(3)
    torque_drift = p.torque_drift_sigma_nm_s * rng_s.standard_normal(3)
    probe_noise = p.probe_noise_sigma_m * rng_s.standard_normal(3)
    (noise_seed,) = ss_sensor.spawn(1)

    return PickDraw(
        outcome=outcome, index=index, attempt=attempt, tree_w=tree,
        stem_angle_deg=angle, stem_azimuth_deg=azimuth, stem_dir_w=stem_dir,
        stiffness=stiffness, rest_length=rest, fruit_radius=radius, fruit_mass=fruit_mass,
        fruit_offset_s=offset, gripper_mass=gripper_mass, gripper_com_s=com,
        grasp_stiffness=kt, grasp_rot_stiffness=kr, slip_threshold=fy,
        slip_hardening=hardening, branch_stiffness=branch, stem_friction=friction,
        stem_friction_stiffness=p.stem_friction_stiffness_n_m, stem_at_surface=p.stem_at_surface,
        pull_start_s=still, target_time_s=target, ramp_s=ramp, speed_m_s=speed,
        post_threshold_s=post, nominal_travel_m=travel,
        palm_elevation_deg=math.degrees(elevation), palm_azimuth_deg=math.degrees(azim),
        palm_roll_deg=math.degrees(roll), sensor2world_rot=rot,
        force_noise=force_noise, torque_noise=torque_noise, force_bias_s=force_bias,
        torque_bias_s=torque_bias, force_drift_s=force_drift, torque_drift_s=torque_drift,
        probe_noise_w=probe_noise, stamp_jitter_sigma=p.stamp_jitter_sigma_s,
        noise_seed=noise_seed,
        fruit_in_sensor_nominal=np.asarray(p.nominal_fruit_in_sensor_m, dtype=float),
        cavity_angle_deg=cavity, cavity_azimuth_deg=cavity_az, stem_length=stem_length,
        node_bending=node_b, node_friction=node_f, cavity_bending=cav_b, cavity_friction=cav_f,
        pivot_stick=p.pivot_stick_stiffness_nm_rad, branch_across=across, branch_along=along,
        branch_dir_w=branch_dir, stick_slip_slide=slide, stick_slip_step=step,
        grasp_offset_s=(np.zeros(3) if dataset is None else dataset.grasp_offset_s),
        seat_offset=seat,
    )
