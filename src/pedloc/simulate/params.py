r"""The simulator's physical and protocol parameters, with their documented defaults.

Every field of :class:`SimParams` is one ``pedloc simulate`` option (``--field-name``,
two values ``LO HI`` for a range drawn uniformly per pick). The defaults are the
project's reference dataset. Where a number comes from the paper (Cravetz, Grimm,
Davidson, *Optimization-Based Mechanical Perception for Peduncle Localization During
Robotic Fruit Harvest*) the table says so; the rest are physically plausible choices
for a compliant apple gripper on a UR5e and the proxy orchard's spring mechanism.

Protocol (the paper's Methods)

==================================  ==================  =====================================
parameter                           default             source / meaning
==================================  ==================  =====================================
n_success, n_failed (arguments)     70, 35              paper: 70 held grasps analysed, 35
                                                        failed grasps that reached 5 N
sample_rate_hz                      500                 paper: sensors sampled at 500 Hz
still_duration_s                    0.2 – 1.0           hand still, grasp settled, before
                                                        the pull
time_to_threshold_median_s          0.35                target time to 5 N for the nominal
time_to_threshold_log_sigma         0.3                 model (sets each pull's speed);
time_to_threshold_range_s           0.25 – 0.9          lognormal, clipped to the range.
                                                        The median is calibrated so that
                                                        held grasps, whose stem is softer
                                                        than nominal (branch in series,
                                                        k spread), reach 5 N in 0.45 s /
                                                        226 samples on average (paper)
ramp_time_s                         0.05 – 0.15         smooth (raised-cosine) speed ramp
max_acceleration_m_s2               1.0                 the arm's Cartesian acceleration
                                                        limit (lengthens the ramp)
max_pull_speed_m_s                  0.10                cruise speed cap
pull_distance_m                     0.15                paper: pulled back 15 cm along the
                                                        palm normal
post_threshold_s                    0.1 – 0.4           recorded past the 5 N sample
palm_elevation_deg                  0 – 90              paper: quarter sphere, horizontal to
palm_azimuth_deg                    -90 – 90            against gravity, +y to -y through +x
                                                        (uniform on the sphere's area)
palm_roll_deg                       -180 – 180          roll of {S} about its z axis
min_pull_stem_cosine                -1                  smallest accepted cos(palm normal,
                                                        stem); -1 accepts all (some pulls
                                                        first slacken the stem), 0 only
                                                        pulls that tension it at once
tree_x_m, tree_y_m, tree_z_m        0.45 – 0.75,        r_O's box in {W} (the paper's probe
                                    -0.2 – 0.2,         points, Fig. 6)
                                    0.3 – 0.65
tension_threshold_n                 5.0                 paper: the window ends at 5 N
==================================  ==================  =====================================

Plant and stem

==================================  ==================  =====================================
nominal_stiffness_n_m               632                 paper: the proxy's spring, 632 N/m
                                                        (``dataset.toml``'s k)
nominal_rest_length_m               0.08                ``dataset.toml``'s l
stiffness_log_sigma                 0.15                true k = nominal × lognormal
rest_length_sigma_m                 0.005               true l = nominal + normal
stem_angle_jitter_deg               2.0                 jitter on the measured stem angles
                                                        (real apples, fall 2021, 3°–63°
                                                        from vertical), azimuth uniform
branch_stiffness_n_m                1500 – 4000         isotropic spring holding r_O
                                                        (``inf``: rigid branch)
stem_at_surface                     true                the stem attaches at the fruit's
                                                        surface, not its centre
==================================  ==================  =====================================

Fruit, gripper, grasp

==================================  ==================  =====================================
nominal_fruit_in_sensor_m           (0, 0, 0.12)        ``dataset.toml``'s fruit centre in
                                                        {S}
fruit_offset_sigma_m                0.003               true fruit centre in the hand, per
                                                        axis, about the nominal
fruit_radius_m                      0.035 – 0.04
fruit_mass_kg                       0.15 – 0.25
gripper_mass_kg                     0.8 – 1.2           below the sensor
gripper_com_z_m                     0.02 – 0.05         its centre of mass along z_S
gripper_com_xy_sigma_m              0.003               and off the axis
grasp_stiffness_success_n_m         1000 – 4000         translational grasp spring, held
grasp_stiffness_failed_n_m          150 – 400           grasps vs failed. Held grasps give
                                                        too: the paper's passively compliant
                                                        hand "often flexes its fingers
                                                        during loading" (Discussion)
grasp_rot_stiffness_success_nm_rad  1 – 5               rotational grasp spring
grasp_rot_stiffness_failed_nm_rad   0.5 – 2
slip_threshold_success_n            20 – 40             extra grasp load at which the fruit
slip_threshold_failed_n             1 – 3               starts to slip (elastoplastic)
slip_hardening_n_m                  60 – 200            isotropic hardening of the slip
stem_friction_n                     0                   Coulomb friction of the spring
                                                        mechanism along the stem (the
                                                        paper's third assumption: energy
                                                        lost); off in the reference
                                                        dataset, the bench dials it up
stem_friction_stiffness_n_m         20000               stiffness of its stick phase
==================================  ==================  =====================================

Sensor and probe

==================================  ==================  =====================================
force_noise_n                       0.05 – 0.1          white noise σ per axis
torque_noise_nm                     0.002 – 0.004
force_bias_sigma_n                  1.0                 per-pick bias σ per axis
torque_bias_sigma_nm                0.03
force_drift_sigma_n_s               0.05                slow linear drift rate σ per axis
torque_drift_sigma_nm_s             0.002
stamp_jitter_sigma_s                1e-4                time stamps about the 2 ms grid
probe_noise_sigma_m                 0.002               probe measurement noise per axis
pose_noise_m                        0                   white noise σ per axis on every
                                                        recorded position of {S} (encoders,
                                                        motion capture); off in the
                                                        reference dataset
orientation_noise_rad               0                   white noise σ per axis of a small
                                                        rotation on every recorded
                                                        orientation; off likewise
==================================  ==================  =====================================

Real-tree effects (all off, or at the reference dataset's value, by default; ``--preset
orchard`` turns them on, see below)

==================================  ==================  =====================================
cavity_angle_deg                    0                   the stem's exit point on the fruit's
                                                        surface, its angle from the
                                                        centre-r_O line (azimuth uniform);
                                                        the tension line then misses the
                                                        fruit centre
stem_length_m                       0 (off)             stem length, exit point to r_O; l
                                                        then follows from radius, exit
                                                        angle and stem length
stem_stiffness_n_m                  0 (off)             true stem stiffness per pick (off:
                                                        nominal × lognormal)
node_bending_nm_rad                 0                   bending stiffness at the tree-side
node_friction_nm                    0                   node, and its Coulomb friction
cavity_bending_nm_rad               0                   the same at the fruit's cavity
cavity_friction_nm                  0
pivot_stick_stiffness_nm_rad        5                   the frictions' stick stiffness
branch_stiffness_across_n_m         0 (off)             anisotropic branch at r_O: soft
branch_stiffness_along_n_m          0 (off)             across its axis, stiff along it
                                                        (replaces branch_stiffness_n_m)
branch_elevation_deg                -30 – 30            its axis's elevation (azimuth
                                                        uniform), drawn per pick
stick_slip_slide_m                  0 (off)             failed grasps slip in plateaus: the
stick_slip_step_n                   0 (off)             slide per plateau, the load gained
                                                        per re-stick (replaces the linear
                                                        hardening of those grasps)
failed_seat_offset_m                0 (off)             failed grasps hold the fruit out at
                                                        the fingertips: its centre this far
                                                        beyond fruit_in_sensor along z_S
                                                        (drawn per failed pick)
grasp_offset_m                      0                   systematic fruit-centre offset in
                                                        the hand, one random direction per
                                                        dataset, on top of each grasp's
                                                        scatter
sensor_crosstalk                    0                   σ of the entries of the sensor's
                                                        6×6 calibration matrix M about the
                                                        identity, drawn once per dataset
                                                        (``W_recorded = M W_true``, SI
                                                        units; ``simulation.toml`` [drawn])
==================================  ==================  =====================================

Presets (``--preset NAME``; options given beside it override it): see
:mod:`pedloc.simulate.presets` (its tables say where each value comes from) and
:func:`preset_params`.

``ideal=True`` (``--ideal``) replaces the violations by :meth:`SimParams.idealised`:
rigid grasp at exactly the nominal ``fruit_in_sensor``, stem at the fruit centre, rigid
branch, k and l nominal, no noise, bias, drift or jitter, exact probe, constant speed from
the pull's start, and only pulls that tension the stem from the first moment.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields, replace
from typing import Any, Final

from ..errors import ConfigError
from .presets import PAPER_PROXY_FIT, PRESETS
from .validate import check_params, option_name

__all__ = ["DEFAULTS", "PAPER", "PAPER_PROXY_FIT", "PRESETS", "ParamDoc", "Range", "SimParams",
           "option_name", "preset_params"]

#: A ``(low, high)`` range, drawn uniformly per pick (``low == high``: that value).
Range = tuple[float, float]

INF: Final = math.inf

#: The paper's numbers the defaults rest on (Cravetz, Grimm, Davidson).
PAPER: Final[dict[str, float]] = {
    "sample_rate_hz": 500.0,
    "stiffness_n_m": 632.0,
    "mean_time_to_threshold_s": 0.45,
    "mean_window_samples": 226.0,
    "n_success": 70.0,
    "n_failed": 35.0,
    "pull_distance_m": 0.15,
    "tension_threshold_n": 5.0,
    "median_loc_err_success_cm": 3.8,
    "median_loc_err_failed_cm": 9.8,
}


def _meta(unit: str, help: str, source: str = "") -> dict[str, str]:
    """A parameter's documentation, kept in its dataclass field's metadata."""
    return {"unit": unit, "help": help, "source": source}


@dataclass(frozen=True)
class SimParams:
    """Physical and protocol parameters of the proxy-orchard simulator.

    Ranges are ``(low, high)`` tuples drawn uniformly per pick; ``low == high`` fixes the
    value (``inf`` for a rigid element). See the module docstring for the table of
    defaults and where they come from. Every field is a ``pedloc simulate`` option.

    Raises
    ------
    ConfigError
        On construction, for a range with ``low > high``, a negative spread, a
        non-positive rate or stiffness, or a value out of its domain.
    """

    # --- protocol ----------------------------------------------------------------
    sample_rate_hz: float = field(
        default=500.0, metadata=_meta("Hz", "F/T and pose sampling rate", "paper: 500 Hz"))
    still_duration_s: Range = field(
        default=(0.2, 1.0), metadata=_meta("s", "hand still before the pull"))
    time_to_threshold_median_s: float = field(
        default=0.35,
        metadata=_meta(
            "s",
            "median target time to reach the threshold with the nominal model",
            "paper: 0.45 s on average",
        ))
    time_to_threshold_log_sigma: float = field(
        default=0.3, metadata=_meta("", "lognormal spread of the target time"))
    time_to_threshold_range_s: Range = field(
        default=(0.25, 0.9), metadata=_meta("s", "clip of the target time"))
    ramp_time_s: Range = field(
        default=(0.05, 0.15),
        metadata=_meta(
            "s",
            "duration of the smooth speed ramp (0: constant speed from the start, no inertia loads)",
        ))
    max_acceleration_m_s2: float = field(
        default=1.0, metadata=_meta("m/s^2", "arm acceleration limit (lengthens the ramp)"))
    max_pull_speed_m_s: float = field(default=0.10, metadata=_meta("m/s", "cruise speed cap"))
    pull_distance_m: float = field(
        default=0.15, metadata=_meta("m", "pull length along -z_S", "paper: 15 cm"))
    post_threshold_s: Range = field(
        default=(0.1, 0.4), metadata=_meta("s", "recording past the threshold sample"))
    palm_elevation_deg: Range = field(
        default=(0.0, 90.0),
        metadata=_meta("deg", "palm normal elevation above horizontal", "paper: quarter sphere"))
    palm_azimuth_deg: Range = field(
        default=(-90.0, 90.0),
        metadata=_meta("deg", "palm normal azimuth from +x (+90: +y)", "paper: quarter sphere"))
    palm_roll_deg: Range = field(
        default=(-180.0, 180.0), metadata=_meta("deg", "roll of {S} about the palm normal"))
    min_pull_stem_cosine: float = field(
        default=-1.0,
        metadata=_meta(
            "",
            "smallest accepted cosine between palm normal and stem direction (0: the stem tensions at once)",
        ))
    tree_x_m: Range = field(
        default=(0.45, 0.75), metadata=_meta("m", "r_O's x range in {W}", "paper: Fig. 6"))
    tree_y_m: Range = field(
        default=(-0.2, 0.2), metadata=_meta("m", "r_O's y range in {W}", "paper: Fig. 6"))
    tree_z_m: Range = field(
        default=(0.3, 0.65), metadata=_meta("m", "r_O's z range in {W}", "paper: Fig. 6"))
    tension_threshold_n: float = field(
        default=5.0, metadata=_meta("N", "tared |F| that ends the window", "paper: 5 N"))
    # --- plant and stem ----------------------------------------------------------
    nominal_stiffness_n_m: float = field(
        default=632.0,
        metadata=_meta("N/m", "nominal stem stiffness (dataset.toml)", "paper: 632 N/m"))
    nominal_rest_length_m: float = field(
        default=0.08, metadata=_meta("m", "nominal rest length (dataset.toml)"))
    stiffness_log_sigma: float = field(
        default=0.15, metadata=_meta("", "true k = nominal * exp(N(0, sigma))"))
    rest_length_sigma_m: float = field(
        default=0.005, metadata=_meta("m", "true l = nominal + N(0, sigma)"))
    stem_angle_jitter_deg: float = field(
        default=2.0, metadata=_meta("deg", "jitter on the measured stem angles"))
    branch_stiffness_n_m: Range = field(
        default=(1500.0, 4000.0),
        metadata=_meta("N/m", "isotropic branch spring at r_O (inf: rigid)"))
    stem_at_surface: bool = field(
        default=True, metadata=_meta("", "stem attached at the fruit's surface (else centre)"))
    stem_stiffness_n_m: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("N/m", "true stem stiffness drawn per pick (0: the nominal times "
                              "--stiffness-log-sigma's lognormal)",
                       "PHYSICS.md 1: a stem's EA/L ~1e5 N/m (E)"))
    cavity_angle_deg: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("deg", "stem exit point on the fruit's surface, its angle from the "
                              "centre-r_O line (0: on the line)",
                       "PHYSICS.md 2: stems direct or inclined, tilt IQR 15-47 deg"))
    stem_length_m: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("m", "stem length, exit point to r_O (0: l from --nominal-rest-length-m "
                            "and --rest-length-sigma-m)", "PHYSICS.md 2: 15-40 mm (E)"))
    node_bending_nm_rad: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("N m/rad", "bending stiffness at the stem's tree-side node",
                       "PHYSICS.md 3: EI/L 0.016-0.7 N m/rad (E)"))
    node_friction_nm: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("N m", "Coulomb friction moment at the tree-side node",
                       "PHYSICS.md 3: pivot hysteresis, below the joint's 0.05 N m (E)"))
    cavity_bending_nm_rad: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("N m/rad", "bending stiffness at the stem's fruit-side end (cavity)",
                       "PHYSICS.md 3: EI/L 0.016-0.7 N m/rad (E)"))
    cavity_friction_nm: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("N m", "Coulomb friction moment at the cavity",
                       "PHYSICS.md 3: pivot hysteresis, below the joint's 0.05 N m (E)"))
    pivot_stick_stiffness_nm_rad: float = field(
        default=5.0, metadata=_meta("N m/rad", "stiffness of the pivot frictions' stick phase"))
    branch_stiffness_across_n_m: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("N/m", "anisotropic branch: stiffness across its axis (0: the isotropic "
                              "--branch-stiffness-n-m)",
                       "PHYSICS.md 1: cantilever 3EI/L^3 100-400 N/m (E); chain 340 N/m (D)"))
    branch_stiffness_along_n_m: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("N/m", "anisotropic branch: stiffness along its axis",
                       "PHYSICS.md 1: a branch hardly stretches (E)"))
    branch_elevation_deg: Range = field(
        default=(-30.0, 30.0),
        metadata=_meta("deg", "branch axis elevation (azimuth uniform), drawn per pick when "
                              "the branch is anisotropic"))
    # --- fruit, gripper, grasp -----------------------------------------------------
    nominal_fruit_in_sensor_m: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.12), metadata=_meta("m", "nominal fruit centre in {S} (dataset.toml)"))
    fruit_offset_sigma_m: float = field(
        default=0.003, metadata=_meta("m", "true fruit centre in the hand, per axis"))
    fruit_radius_m: Range = field(default=(0.035, 0.04), metadata=_meta("m", "fruit radius"))
    fruit_mass_kg: Range = field(default=(0.15, 0.25), metadata=_meta("kg", "fruit mass"))
    gripper_mass_kg: Range = field(
        default=(0.8, 1.2), metadata=_meta("kg", "gripper mass below the sensor"))
    gripper_com_z_m: Range = field(
        default=(0.02, 0.05), metadata=_meta("m", "gripper centre of mass along z_S"))
    gripper_com_xy_sigma_m: float = field(
        default=0.003, metadata=_meta("m", "gripper centre of mass off the axis"))
    grasp_stiffness_success_n_m: Range = field(
        default=(1000.0, 4000.0),
        metadata=_meta("N/m", "translational grasp stiffness, held grasps"))
    grasp_stiffness_failed_n_m: Range = field(
        default=(150.0, 400.0),
        metadata=_meta("N/m", "translational grasp stiffness, failed grasps"))
    grasp_rot_stiffness_success_nm_rad: Range = field(
        default=(1.0, 5.0), metadata=_meta("N m/rad", "rotational grasp stiffness, held grasps"))
    grasp_rot_stiffness_failed_nm_rad: Range = field(
        default=(0.5, 2.0), metadata=_meta("N m/rad", "rotational grasp stiffness, failed grasps"))
    slip_threshold_success_n: Range = field(
        default=(20.0, 40.0), metadata=_meta("N", "extra grasp load before slipping, held grasps"))
    slip_threshold_failed_n: Range = field(
        default=(1.0, 3.0), metadata=_meta("N", "extra grasp load before slipping, failed grasps"))
    slip_hardening_n_m: Range = field(
        default=(60.0, 200.0), metadata=_meta("N/m", "isotropic hardening of the slip"))
    stem_friction_n: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("N", "Coulomb friction along the stem (spring mechanism; 0: none)"))
    stem_friction_stiffness_n_m: float = field(
        default=20000.0, metadata=_meta("N/m", "stiffness of the stem friction's stick phase"))
    stick_slip_slide_m: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("m", "failed grasps: slide per slip plateau (0: no stick-slip)",
                       "PHYSICS.md 4: |F| flat ~0.5 s while the fruit slides"))
    stick_slip_step_n: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("N", "failed grasps: load gained per re-stick between plateaus",
                       "examples/proxy_picks failed picks"))
    failed_seat_offset_m: Range = field(
        default=(0.0, 0.0),
        metadata=_meta("m", "failed grasps: the fruit held out at the fingertips, not seated "
                            "against the palm: its centre this far beyond fruit_in_sensor "
                            "along z_S (0: seated)",
                       "paper: its first assumption, a power grasp with the fruit against "
                       "the palm, is what failed grasps violate"))
    grasp_offset_m: float = field(
        default=0.0,
        metadata=_meta("m", "systematic fruit-centre offset in the hand, one direction and "
                            "length per dataset", "PHYSICS.md 4: fruit_in_sensor measured "
                                                  "by hand"))
    # --- sensor and probe ----------------------------------------------------------
    force_noise_n: Range = field(
        default=(0.05, 0.1), metadata=_meta("N", "white force noise sigma per axis"))
    torque_noise_nm: Range = field(
        default=(0.002, 0.004), metadata=_meta("N m", "white torque noise sigma per axis"))
    force_bias_sigma_n: float = field(
        default=1.0, metadata=_meta("N", "per-pick force bias sigma per axis"))
    torque_bias_sigma_nm: float = field(
        default=0.03, metadata=_meta("N m", "per-pick torque bias sigma per axis"))
    force_drift_sigma_n_s: float = field(
        default=0.05, metadata=_meta("N/s", "force drift rate sigma per axis"))
    torque_drift_sigma_nm_s: float = field(
        default=0.002, metadata=_meta("N m/s", "torque drift rate sigma per axis"))
    stamp_jitter_sigma_s: float = field(
        default=1e-4, metadata=_meta("s", "time stamp jitter sigma (clipped at 4 sigma)"))
    probe_noise_sigma_m: float = field(
        default=0.002, metadata=_meta("m", "probe measurement noise per axis"))
    # the recorded pose's own noise: drawn from a stream of its own after everything else
    pose_noise_m: float = field(
        default=0.0, metadata=_meta("m", "white noise sigma per axis on each recorded position"))
    orientation_noise_rad: float = field(
        default=0.0,
        metadata=_meta("rad", "white noise sigma per axis on each recorded orientation"))

    sensor_crosstalk: float = field(
        default=0.0,
        metadata=_meta("", "F/T calibration error: sigma of the 6x6 gain and cross-talk "
                           "matrix's entries about identity, SI units, one matrix per dataset",
                       "PHYSICS.md 4: ~1 % (vendors' data sheets)"))

    def __post_init__(self) -> None:
        check_params(self)

    def idealised(self) -> SimParams:
        """These parameters with every violation of the paper's model turned off.

        Rigid grasp at exactly the nominal ``fruit_in_sensor`` (no systematic offset),
        the stem at the fruit centre with no end moments, a rigid isotropic branch, no
        friction along the stem, no stick-slip, an exactly calibrated sensor, true k and l
        equal to the nominal ones, no sensor or pose noise,
        bias, drift or stamp jitter, an exact probe, constant speed from the pull's start
        (no ramp, so no inertia loads) and only pull directions that tension the stem from
        the first moment (``min_pull_stem_cosine >= 0``).
        """
        rigid = (INF, INF)
        return replace(
            self,
            ramp_time_s=(0.0, 0.0),
            min_pull_stem_cosine=max(self.min_pull_stem_cosine, 0.0),
            stiffness_log_sigma=0.0,
            rest_length_sigma_m=0.0,
            branch_stiffness_n_m=rigid,
            stem_at_surface=False,
            stem_friction_n=(0.0, 0.0),
            cavity_angle_deg=(0.0, 0.0),
            stem_length_m=(0.0, 0.0),
            stem_stiffness_n_m=(0.0, 0.0),
            node_bending_nm_rad=(0.0, 0.0),
            node_friction_nm=(0.0, 0.0),
            cavity_bending_nm_rad=(0.0, 0.0),
            cavity_friction_nm=(0.0, 0.0),
            branch_stiffness_across_n_m=(0.0, 0.0),
            branch_stiffness_along_n_m=(0.0, 0.0),
            stick_slip_slide_m=(0.0, 0.0),
            stick_slip_step_n=(0.0, 0.0),
            failed_seat_offset_m=(0.0, 0.0),
            grasp_offset_m=0.0,
            sensor_crosstalk=0.0,
            fruit_offset_sigma_m=0.0,
            grasp_stiffness_success_n_m=rigid,
            grasp_stiffness_failed_n_m=rigid,
            grasp_rot_stiffness_success_nm_rad=rigid,
            grasp_rot_stiffness_failed_nm_rad=rigid,
            slip_threshold_success_n=rigid,
            slip_threshold_failed_n=rigid,
            force_noise_n=(0.0, 0.0),
            torque_noise_nm=(0.0, 0.0),
            force_bias_sigma_n=0.0,
            torque_bias_sigma_nm=0.0,
            force_drift_sigma_n_s=0.0,
            torque_drift_sigma_nm_s=0.0,
            stamp_jitter_sigma_s=0.0,
            probe_noise_sigma_m=0.0,
            pose_noise_m=0.0,
            orientation_noise_rad=0.0,
        )

    def as_dict(self) -> dict[str, Any]:
        """The fields as plain values (tuples become lists), for ``simulation.toml``."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in fields(self)}


@dataclass(frozen=True)
class ParamDoc:
    """One documented parameter: its default, unit, meaning and source.

    Attributes
    ----------
    name : str
        The :class:`SimParams` field.
    default : object
        Its default value.
    unit : str
        SI unit ("" when dimensionless or boolean).
    help : str
        What it means.
    source : str
        Where the number comes from ("" for a plausible choice of ours).
    """

    name: str
    default: Any
    unit: str
    help: str
    source: str


def _defaults() -> dict[str, ParamDoc]:
    out = {}
    for f in fields(SimParams):
        default = f.default if f.default is not MISSING else None
        out[f.name] = ParamDoc(f.name, default, f.metadata["unit"], f.metadata["help"],
                               f.metadata["source"])
    return out


#: The reference dataset's parameters, field by field (see the module docstring's table).
DEFAULTS: Final[dict[str, ParamDoc]] = _defaults()


def preset_params(name: str, **overrides: Any) -> SimParams:
    """The parameters of preset `name` (:data:`PRESETS`), with `overrides` on top.

    Raises
    ------
    ConfigError
        For an unknown preset, or a value out of its domain.
    """
    if name not in PRESETS:
        raise ConfigError(f"--preset: unknown preset {name!r} (choose from "
                          f"{', '.join(sorted(PRESETS))})")
    names = {f.name for f in fields(SimParams)}
    unknown = sorted(set(PRESETS[name]) - names)
    if unknown:
        raise ConfigError(f"--preset {name}: not options of pedloc simulate: "
                          f"{', '.join(unknown)}")
    return replace(SimParams(), **{**PRESETS[name], **overrides})
