"""Drawing one pick's parameters from :class:`~pedloc.simulate.params.SimParams`.

Each pick has its own random streams, derived from the dataset seed, the outcome, the
pick's index within its outcome and the attempt (a pick that does not reach the threshold
within the pull is drawn again): ``SeedSequence(seed, spawn_key=(outcome, index,
attempt))``, spawned into three children — plant, fruit, grasp and protocol; the palm
direction (rejection-sampled, so its consumption varies); and the sensor (constants, then
the noise arrays once the recording's length is known). Every draw is made whether or not
its spread is zero, so turning one violation on or off leaves the others' values alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from .params import Range, SimParams
from .physics import GRAVITY_W, nominal_pull_to_threshold
from .stem_angles import stem_angles_from_vertical_deg

__all__ = ["OUTCOME_CODES", "PickDraw", "draw_pick", "pick_seed"]

Array = NDArray[np.float64]
Outcome = Literal["success", "failed"]

#: Spawn-key codes of the outcomes.
OUTCOME_CODES: dict[str, int] = {"success": 1, "failed": 2}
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
        return np.asarray(self.fruit_in_sensor_nominal + self.fruit_offset_s)

    @property
    def fruit0_w(self) -> Array:
        """The fruit centre at rest, r_O - l u, m."""
        return np.asarray(self.tree_w - self.rest_length * self.stem_dir_w)

    @property
    def attach_offset_w(self) -> Array:
        """Fruit centre to the stem's fruit-side end at rest: the surface point facing r_O."""
        if not self.stem_at_surface:
            return np.zeros(3)
        return np.asarray(self.fruit_radius * self.stem_dir_w)

    @property
    def stem_rest_m(self) -> float:
        """The spring's rest length from r_O to its fruit-side end, m."""
        return self.rest_length - (self.fruit_radius if self.stem_at_surface else 0.0)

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


def _palm_rotation(elevation: float, azimuth: float, roll: float) -> Array:
    """{S}'s orientation with z_S at (elevation, azimuth) and `roll` about it (radians).

    ``R = Rz(azimuth) Ry(pi/2 - elevation) Rz(roll)``, so
    ``z_S = (cos e cos a, cos e sin a, sin e)``.
    """
    return np.asarray(
        Rotation.from_euler("ZYZ", [azimuth, math.pi / 2 - elevation, roll]).as_matrix())


def draw_pick(
    seed: int, outcome: Outcome, index: int, attempt: int, params: SimParams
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

    Returns
    -------
    PickDraw

    Raises
    ------
    ConfigError
        If no palm direction satisfies ``min_pull_stem_cosine`` within many draws.
    """
    ss_plant, ss_dir, ss_sensor = pick_seed(seed, outcome, index, attempt).spawn(3)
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
    )
