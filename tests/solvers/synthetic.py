"""Windows built directly from the spring model: a straight pull at constant speed."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pedloc.frames import rpy_to_matrix
from pedloc.model import StemModel
from pedloc.window import Window

Array = NDArray[np.float64]

K, L = 632.0, 0.08
STEM = StemModel(stiffness=K, rest_length=L)
FRUIT_IN_SENSOR = np.array([0.0, 0.0, 0.12])
R_O = np.array([0.6, 0.05, 0.5])


def stem_direction(elevation_deg: float = 60.0, azimuth_deg: float = 30.0) -> Array:
    """Unit vector from the fruit to the attachment point."""
    el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def pull_direction(stem: Array, angle_deg: float) -> Array:
    """A unit pull direction at `angle_deg` from straight away from the attachment."""
    away = -stem
    side = np.cross(stem, [0.0, 0.0, 1.0])
    if np.linalg.norm(side) < 1e-6:
        side = np.cross(stem, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    a = np.radians(angle_deg)
    return np.cos(a) * away + np.sin(a) * side


def make_window(
    *,
    angle_deg: float = 0.0,
    n: int = 250,
    threshold_n: float = 5.0,
    r_o: Array = R_O,
    stem_dir: Array | None = None,
    stiffness: float = K,
    rest_length: float = L,
    fruit_offset_s: Array | None = None,
    stem_end_m: float = 0.0,
    force_noise_n: float = 0.0,
    torque_noise_nm: float = 0.0,
    rng: np.random.Generator | None = None,
    rpy: tuple[float, float, float] = (0.3, -0.2, 0.5),
    constant_force_n: float | None = None,
    dt: float = 0.002,
) -> Window:
    """A window of a straight pull at constant speed.

    The fruit's true centre is ``fruit_in_sensor + fruit_offset_s`` in {S} (the window
    reports the nominal one); the stem ends ``stem_end_m`` from the centre, towards the
    attachment at rest; the force follows the spring model to ``threshold_n`` over `n`
    samples; the torque is the force's moment about {W}'s origin with its line through
    r_O.
    """
    stem_dir = stem_direction() if stem_dir is None else np.asarray(stem_dir, dtype=float)
    rot = rpy_to_matrix(np.asarray(rpy))
    offset = np.zeros(3) if fruit_offset_s is None else np.asarray(fruit_offset_s, float)
    centre0 = r_o - rest_length * stem_dir
    end_offset_w = stem_end_m * stem_dir
    l_stem = rest_length - stem_end_m
    pull = pull_direction(stem_dir, angle_deg)
    # pull distance that reaches the threshold (bisection on the spring law)
    lo, hi = 0.0, 0.5
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        e = centre0 + end_offset_w + mid * pull
        f = stiffness * (np.linalg.norm(r_o - e) - l_stem)
        lo, hi = (mid, hi) if f < threshold_n else (lo, mid)
    s = np.linspace(0.0, hi, n)
    centre = centre0 + s[:, None] * pull
    end = centre + end_offset_w
    dvec = r_o - end
    dist = np.linalg.norm(dvec, axis=1)
    force = (stiffness * np.maximum(dist - l_stem, 0.0) / dist)[:, None] * dvec
    if constant_force_n is not None:
        force = np.tile(constant_force_n * stem_dir, (n, 1))
    torque = np.cross(np.broadcast_to(r_o, force.shape), force)
    sensor_pos = centre - (rot @ (FRUIT_IN_SENSOR + offset))
    if rng is not None and (force_noise_n or torque_noise_nm):
        force_noise = force_noise_n * rng.standard_normal(force.shape)
        torque_noise = torque_noise_nm * rng.standard_normal(force.shape)
        force = force + force_noise
        # noise is what the sensor adds in {S}: the adjoint carries it into {W}
        torque = torque + torque_noise + np.cross(sensor_pos, force_noise)
    rots = np.broadcast_to(rot, (n, 3, 3)).copy()
    fruit_nominal = sensor_pos + FRUIT_IN_SENSOR @ rot.T
    return Window(
        stamp_s=np.arange(n, dtype=float) * dt,
        force_w=force,
        torque_w=torque,
        fruit_w=fruit_nominal,
        sensor2world_rot=rots,
        sensor2world_pos=sensor_pos,
        start_index=0,
        end_index=n - 1,
        tare_force_s=np.zeros(3),
        tare_torque_s=np.zeros(3),
        n_still=50,
        pull_start_given=False,
        fruit_in_sensor=FRUIT_IN_SENSOR.copy(),
    )
