"""What the simulator hands to a writer: per pick the recorded streams and the truth.

A writer (``writer.py``: CSV in pose form; later joint CSV, ROS bags) needs only a
:class:`SimResult`: the dataset's nominal model (``dataset.toml``), and per pick the
stamps, the wrench in {S} and the pose of {S} in {W} (:class:`SimPick`), the probe
point, and the truth (:class:`PickTruth`, one row of ``truth.csv``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Literal

import numpy as np

from .._typing import Array
from .params import SimParams

__all__ = ["NominalModel", "PickState", "PickTruth", "SimPick", "SimResult"]

Outcome = Literal["success", "failed"]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class NominalModel:
    """The dataset-level values written to ``dataset.toml`` (SPEC.md).

    Attributes
    ----------
    stiffness : float
        Nominal k, N/m.
    rest_length : float
        Nominal l, m.
    fruit_in_sensor : tuple of 3 floats
        Nominal fruit centre in {S}, m.
    tension_threshold : float
        N.
    force_sign : int
        +1: the recorded wrench is what the environment exerts on the hand.
    robot_model : str
        UR model for joint-form writers.
    flange_to_sensor : tuple of 6 floats
        {S} in ``tool0``: x y z (m), roll pitch yaw (rad).
    wrench_topic, pose_topic, joint_states_topic : str
        ROS topics for bag writers.
    """

    stiffness: float
    rest_length: float
    fruit_in_sensor: Vec3
    tension_threshold: float
    force_sign: int = 1
    robot_model: str = "ur5e"
    flange_to_sensor: tuple[float, float, float, float, float, float] = (
        0.0, 0.0, 0.0375, 0.0, 0.0, 0.0)
    wrench_topic: str = "/force_torque_sensor_broadcaster/wrench"
    pose_topic: str = "/tool_pose"
    joint_states_topic: str = "/joint_states"

    @classmethod
    def from_params(cls, params: SimParams) -> NominalModel:
        """The nominal model the simulator's parameters describe."""
        return cls(
            stiffness=params.nominal_stiffness_n_m,
            rest_length=params.nominal_rest_length_m,
            fruit_in_sensor=params.nominal_fruit_in_sensor_m,
            tension_threshold=params.tension_threshold_n,
        )


@dataclass(frozen=True)
class PickTruth:
    """Everything drawn or solved for one pick (one row of ``truth.csv``); SI units.

    Vectors are in {W} unless their name says ``_s`` ({S}). pedloc never reads this.

    Attributes
    ----------
    trial, outcome : str
    attempt : int
        Draws of this pick before it reached the threshold within the pull (0: first).
    r_o_w : 3 floats
        The true tree-side attachment point r_O (unloaded branch, probe without noise), m.
    probe_w : 3 floats
        What ``trials.csv`` says (r_O plus probe noise), m.
    stiffness_n_m, rest_length_m : float
        True k and l (l: r_O to the fruit centre at rest).
    fruit0_w : 3 floats
        The fruit centre at rest (t = 0), m.
    pull_dir_w : 3 floats
        Unit direction the hand moves in (-z_S).
    pull_speed_m_s, ramp_s, pull_start_s : float
        Cruise speed, ramp duration (0: none), when the pull begins (exact time base).
    target_time_s, nominal_travel_m : float
        The drawn time to threshold for the nominal model and that model's travel to it.
    post_threshold_s : float
        Recording past the threshold, s.
    threshold_time_s, time_to_threshold_s : float
        When the noise-free tared |F| first reaches the threshold, and that minus the
        pull's start, s.
    window_samples : int
        Samples from the last still one (at or before the pull's start) to the threshold
        sample, inclusive.
    n_samples : int
        Samples recorded.
    travel_at_threshold_m : float
        Hand travel at the threshold sample, m.
    fruit_shift_at_threshold_m, slip_at_threshold_m : float
        |fruit centre moved in the hand| since rest, and the slip part of it, m.
    fruit_rotation_at_threshold_rad : float
        The fruit's rotation in the hand, rad.
    branch_shift_at_threshold_m : float
        How far the tree-side point moved under load, m.
    stem_angle_deg, stem_azimuth_deg : float
        Stem direction: angle from vertical, azimuth from +x.
    stem_dir_w : 3 floats
        Unit stem direction, fruit towards r_O.
    palm_elevation_deg, palm_azimuth_deg, palm_roll_deg : float
    palm_normal_w : 3 floats
        z_S in {W}.
    pull_stem_cosine : float
        cos(palm normal, stem): negative when the pull first slackens the stem.
    fruit_radius_m, fruit_mass_kg : float
    fruit_offset_s : 3 floats
        True fruit centre in {S} minus the nominal one, m.
    gripper_mass_kg : float
    gripper_com_s : 3 floats
        Gripper centre of mass in {S}, m.
    grasp_stiffness_n_m, grasp_rot_stiffness_nm_rad, slip_threshold_n, slip_hardening_n_m
        The grasp (``inf``: rigid / never slips).
    branch_stiffness_n_m, series_stiffness_n_m : float
        k_b (``inf``: rigid) and k k_b / (k + k_b).
    stem_friction_n : float
        Coulomb friction along the stem (the spring mechanism's), N.
    stem_at_surface : bool
    attach_offset_w : 3 floats
        Fruit centre to the stem's fruit-side end at rest, m.
    force_noise_n, torque_noise_nm : float
        White noise σ.
    force_bias_s, torque_bias_s, force_drift_s, torque_drift_s : 3 floats
        N, N m, N/s, N m/s.
    stamp_jitter_sigma_s : float
    newton_max_residual : float
        Largest equilibrium residual left over the recording (N or N m).
    cavity_angle_deg, cavity_azimuth_deg : float
        The stem's exit point: its angle from the centre-r_O line, and the azimuth of
        that tilt about the line.
    stem_length_m : float
        The drawn stem length (0: not drawn; l from the nominal and its spread), m.
    stem_rest_m : float
        The stem's rest length, exit point to r_O, m.
    node_bending_nm_rad, node_friction_nm, cavity_bending_nm_rad, cavity_friction_nm : float
        The moments at the stem's ends: bending stiffness and Coulomb friction.
    branch_stiffness_across_n_m, branch_stiffness_along_n_m : float
        The anisotropic branch (0: isotropic ``branch_stiffness_n_m``).
    branch_dir_w : 3 floats
        The branch's axis.
    stick_slip_slide_m, stick_slip_step_n : float
        Stick-slip of a failed grasp: slide per plateau and load gained per re-stick.
    grasp_offset_s : 3 floats
        The dataset's systematic fruit-centre offset in {S} (the same on every pick), m.
    fruit_in_sensor_true_s : 3 floats
        The fruit's true place in the hand: nominal + systematic offset + this grasp's
        scatter, m.
    stem_force_angle_at_threshold_deg : float
        Angle between the stem's force on the fruit and the stem at the threshold sample
        (0: a pure pull along the stem).
    cavity_moment_at_threshold_nm : float
        |pure moment of the cavity end on the fruit| at the threshold sample, N m.
    """

    trial: str
    outcome: Outcome
    attempt: int
    r_o_w: Vec3
    probe_w: Vec3
    stiffness_n_m: float
    rest_length_m: float
    fruit0_w: Vec3
    pull_dir_w: Vec3
    pull_speed_m_s: float
    ramp_s: float
    pull_start_s: float
    target_time_s: float
    nominal_travel_m: float
    post_threshold_s: float
    threshold_time_s: float
    time_to_threshold_s: float
    window_samples: int
    n_samples: int
    travel_at_threshold_m: float
    fruit_shift_at_threshold_m: float
    slip_at_threshold_m: float
    fruit_rotation_at_threshold_rad: float
    branch_shift_at_threshold_m: float
    stem_angle_deg: float
    stem_azimuth_deg: float
    stem_dir_w: Vec3
    palm_elevation_deg: float
    palm_azimuth_deg: float
    palm_roll_deg: float
    palm_normal_w: Vec3
    pull_stem_cosine: float
    fruit_radius_m: float
    fruit_mass_kg: float
    fruit_offset_s: Vec3
    gripper_mass_kg: float
    gripper_com_s: Vec3
    grasp_stiffness_n_m: float
    grasp_rot_stiffness_nm_rad: float
    slip_threshold_n: float
    slip_hardening_n_m: float
    branch_stiffness_n_m: float
    stem_friction_n: float
    series_stiffness_n_m: float
    stem_at_surface: bool
    attach_offset_w: Vec3
    force_noise_n: float
    torque_noise_nm: float
    force_bias_s: Vec3
    torque_bias_s: Vec3
    force_drift_s: Vec3
    torque_drift_s: Vec3
    stamp_jitter_sigma_s: float
    newton_max_residual: float
    cavity_angle_deg: float = 0.0
    cavity_azimuth_deg: float = 0.0
    stem_length_m: float = 0.0
    stem_rest_m: float = 0.0
    node_bending_nm_rad: float = 0.0
    node_friction_nm: float = 0.0
    cavity_bending_nm_rad: float = 0.0
    cavity_friction_nm: float = 0.0
    branch_stiffness_across_n_m: float = 0.0
    branch_stiffness_along_n_m: float = 0.0
    branch_dir_w: Vec3 = (0.0, 0.0, 0.0)
    stick_slip_slide_m: float = 0.0
    stick_slip_step_n: float = 0.0
    grasp_offset_s: Vec3 = (0.0, 0.0, 0.0)
    fruit_in_sensor_true_s: Vec3 = (0.0, 0.0, 0.0)
    stem_force_angle_at_threshold_deg: float = 0.0
    cavity_moment_at_threshold_nm: float = 0.0

    def as_row(self) -> dict[str, str | int | float | bool]:
        """The fields as one flat row; a vector ``v`` becomes ``v_x, v_y, v_z``."""
        row: dict[str, str | int | float | bool] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                for axis, v in zip("xyz", value, strict=True):
                    row[f"{f.name}_{axis}"] = v
            else:
                row[f.name] = value
        return row


@dataclass(frozen=True)
class PickState:
    """The noise-free internal state at every recorded sample (for tests and plots), {W}.

    Attributes
    ----------
    time_s : ndarray, shape (n,)
        The exact sample instants (the recorded stamps carry jitter).
    hand_acc_w : ndarray, shape (n, 3)
        The hand's prescribed acceleration, m/s².
    fruit_w : ndarray, shape (n, 3)
        Fruit centre, m.
    attach_w : ndarray, shape (n, 3)
        The stem's fruit-side end (where the stem force acts), m.
    stem_force_w : ndarray, shape (n, 3)
        Force of the stem on the fruit, N.
    branch_point_w : ndarray, shape (n, 3)
        The loaded tree-side point, m.
    gripper_com_w : ndarray, shape (n, 3)
        Gripper centre of mass, m.
    rotation_w : ndarray, shape (n, 3)
        Fruit rotation vector relative to rest, rad.
    slip_w : ndarray, shape (n, 3)
        Plastic slip of the fruit in the hand, m.
    deflection_w : ndarray, shape (n, 3)
        Fruit centre relative to its grasp anchor, m.
    force_clean_s, torque_clean_s : ndarray, shape (n, 3)
        The sensor wrench without noise, bias or drift, N, N m.
    """

    time_s: Array
    hand_acc_w: Array
    fruit_w: Array
    attach_w: Array
    stem_force_w: Array
    branch_point_w: Array
    gripper_com_w: Array
    rotation_w: Array
    slip_w: Array
    deflection_w: Array
    force_clean_s: Array
    torque_clean_s: Array


@dataclass(frozen=True)
class SimPick:
    """One simulated pick as recorded.

    Attributes
    ----------
    trial : str
    outcome : {"success", "failed"}
    stamps_s : ndarray, shape (n,)
        Recorded time stamps from the recording's start (with jitter), s.
    force_s, torque_s : ndarray, shape (n, 3)
        Wrench in {S}, torque about {S}'s origin (N, N m), ``force_sign = +1``.
    sensor2world_pos : ndarray, shape (n, 3)
        {S}'s origin in {W}, m.
    sensor2world_quat : ndarray, shape (n, 4)
        {S}'s orientation in {W}, x y z w.
    probe_w : ndarray, shape (3,)
        The probe measurement of r_O, m.
    truth : PickTruth
    state : PickState
    """

    trial: str
    outcome: Outcome
    stamps_s: Array
    force_s: Array
    torque_s: Array
    sensor2world_pos: Array
    sensor2world_quat: Array
    probe_w: Array
    truth: PickTruth
    state: PickState

    @property
    def n_samples(self) -> int:
        """Samples recorded."""
        return int(self.stamps_s.shape[0])


@dataclass(frozen=True)
class SimResult:
    """A simulated dataset in memory.

    Attributes
    ----------
    picks : tuple of SimPick
        In ``trials.csv`` order.
    nominal : NominalModel
        What ``dataset.toml`` says.
    params : SimParams
        The parameters used (idealised when ``ideal``).
    seed : int
    ideal : bool
    elapsed_s : float
        Wall time of the simulation, s.
    redraws : int
        Picks drawn again because they did not reach the threshold within the pull.
    sensor_matrix : ndarray, shape (6, 6)
        The sensor's true calibration error M, ``W_recorded = M W_true`` (W = F, τ in N,
        N m); identity when exact.
    grasp_offset_s : 3 floats
        The systematic fruit-centre offset in {S} every pick shares, m.
    """

    picks: tuple[SimPick, ...]
    nominal: NominalModel
    params: SimParams
    seed: int
    ideal: bool
    elapsed_s: float = 0.0
    redraws: int = 0
    sensor_matrix: Array = field(default_factory=lambda: np.eye(6))
    grasp_offset_s: Vec3 = (0.0, 0.0, 0.0)

    def pick(self, trial: str) -> SimPick:
        """The pick called `trial` (``KeyError`` if absent)."""
        for p in self.picks:
            if p.trial == trial:
                return p
        raise KeyError(trial)

    def outcome(self, outcome: Outcome) -> tuple[SimPick, ...]:
        """The picks with this outcome."""
        return tuple(p for p in self.picks if p.outcome == outcome)
