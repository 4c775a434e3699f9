r"""The simulator's presets: named sets of ``pedloc simulate`` options and where each value
comes from.

Presets (``--preset NAME``; options given beside it override it): :data:`PRESETS`, applied
by :func:`pedloc.simulate.params.preset_params`.

``--preset orchard``: every real-tree effect on at the magnitudes of PHYSICS.md (the
project's notes on real trees, with sources; F: stated by a source, D: derived from
public data, E: an estimate). Where it gives a range the preset draws over it (its
interquartile range where one is given); a range spanning more than a decade is drawn
over its middle third on a log scale (mid-range). Nothing here is tuned to any method's
result.

====================================  ================  ===================================
option                                orchard           source (PHYSICS.md section)
====================================  ================  ===================================
cavity_angle_deg                      15 – 47           2: fruit-axis tilt on real trees,
                                                        IQR 15–47° (D); stems "direct or
                                                        inclined"
stem_length_m                         0.015 – 0.04      2: 15–40 mm (E)
fruit_radius_m                        0.035 – 0.04      2: diameter 74.9 ± 4.8 mm (D), ±1σ
nominal_rest_length_m                 0.065             the mid radius + mid stem length
                                                        (what dataset.toml would say)
stem_stiffness_n_m                    5e4 – 2e5         1: EA/L ≈ 1e5 N/m (E)
nominal_stiffness_n_m                 340               1: chain secant stiffness, median
                                                        340 N/m (D): dataset.toml's k
branch_stiffness_across_n_m           243 – 423         1: the chain's IQR 243–423 N/m (D),
                                                        mostly the branch bending (3EI/L³
                                                        100–400 N/m, E)
branch_stiffness_along_n_m            1e4 – 1e5         1: "hardly along it" (E: ≥ 30× across)
node_bending_nm_rad,                  0.056 – 0.2       3: 0.016–0.7 N m/rad (E), middle
cavity_bending_nm_rad                                   third on a log scale
node_friction_nm, cavity_friction_nm  0 – 0.02          3: pivot hysteresis (E: up to 40 %
                                                        of the joint's 0.05 N m strength, F)
stick_slip_slide_m                    0.01 – 0.03       4: plateaus of ~0.5 s (E: at the
                                                        pulls' 2–6 cm/s)
stick_slip_step_n                     0.5 – 1.5         4 and examples/proxy_picks' failed
                                                        picks (E)
grasp_offset_m                        0.003             4: "a few mm", the same on every
                                                        pick (E)
sensor_crosstalk                      0.01              4: ~1 % of reading (vendors' data
                                                        sheets)
====================================  ================  ===================================

Pose noise is not part of the preset.

``--preset paper_proxy``: the paper's own rig: the 632 N/m spring mechanism (the
reference dataset's nominal), its passively compliant hand, 70 held + 35 failed grasps;
the parameters the paper does not give are set so that the paper's method on it lands
near its Table I (held 3.8 cm / 16.8° / 0.63 N², failed 9.8 cm / 3.07 N²). This is the
one preset fitted to a method's published numbers, because it stands for that rig; how
each value was set is in :data:`PAPER_PROXY_FIT`.

====================================  ================  ===================================
option                                paper_proxy       fitted to (paper's Table I)
====================================  ================  ===================================
fruit_offset_sigma_m                  0.017             held 3.8 cm, 16.8°
rest_length_sigma_m                   0.03              held 16.8° at 3.8 cm
failed_seat_offset_m                  0.05 – 0.07       failed 9.8 cm
grasp_stiffness_failed_n_m            250 – 550         failed 3.07 N²
slip_threshold_failed_n               6 – 12            failed grasps reach 5 N first
====================================  ================  ===================================

Seed 0, ``pedloc evaluate --method paper``: held 3.57 cm / 18.8° / 0.65 N², failed 9.10 cm /
3.05 N² (paper 3.8 / 16.8 / 0.63, 9.8 / 3.07).
"""

from __future__ import annotations

from typing import Any, Final

__all__ = ["PAPER_PROXY_FIT", "PRESETS"]


#: ``--preset``: option name (a :class:`SimParams` field) -> value, applied over the
#: defaults. ``orchard`` follows PHYSICS.md (module docstring's table); ``paper_proxy``
#: stands for the paper's rig (:data:`PAPER_PROXY_FIT`).
PRESETS: Final[dict[str, dict[str, Any]]] = {
    "orchard": {
        "cavity_angle_deg": (15.0, 47.0),
        "stem_length_m": (0.015, 0.04),
        "fruit_radius_m": (0.035, 0.04),
        "nominal_rest_length_m": 0.065,
        "stem_stiffness_n_m": (5e4, 2e5),
        "nominal_stiffness_n_m": 340.0,
        "branch_stiffness_across_n_m": (243.0, 423.0),
        "branch_stiffness_along_n_m": (1e4, 1e5),
        "node_bending_nm_rad": (0.056, 0.2),
        "cavity_bending_nm_rad": (0.056, 0.2),
        "node_friction_nm": (0.0, 0.02),
        "cavity_friction_nm": (0.0, 0.02),
        "stick_slip_slide_m": (0.01, 0.03),
        "stick_slip_step_n": (0.5, 1.5),
        "grasp_offset_m": 0.003,
        "sensor_crosstalk": 0.01,
    },
    "paper_proxy": {
        "fruit_offset_sigma_m": 0.017,
        "rest_length_sigma_m": 0.03,
        "failed_seat_offset_m": (0.05, 0.07),
        "grasp_stiffness_failed_n_m": (250.0, 550.0),
        "slip_threshold_failed_n": (6.0, 12.0),
    },
}

#: How each ``paper_proxy`` value was set: option -> the published number it was fitted
#: to (seed 0, 70 + 35 picks, ``pedloc evaluate --method paper``; a handful of runs, each
#: value tried at two or three settings). Everything else is the reference dataset, which
#: already is the paper's rig: the 632 N/m mechanism, a compliant hand (held 1-4 kN/m),
#: 70 + 35 picks, its noise (which alone gives the held MSE: 0.61 N^2, paper 0.63).
PAPER_PROXY_FIT: Final[dict[str, str]] = {
    "fruit_offset_sigma_m": "held 3.8 cm and 16.8 deg, with rest_length_sigma_m: where the "
                            "passively compliant hand holds the fruit scatters across as well "
                            "as along the stem. 0.014 / 0.015 / 0.017 m (with l's sigma "
                            "0.03 / 0.04 / 0.03 m) gave held medians 3.16 cm 16.7 deg / "
                            "3.56 cm 16.9 deg / 3.57 cm 18.8 deg",
    "rest_length_sigma_m": "held 16.8 deg at 3.8 cm: the paper's errors are more along the "
                           "stem than an isotropic scatter gives (3.05 cm with 20.1 deg at "
                           "0.005 m); the model is given one l while the mechanism's rest "
                           "state, with friction in it, varies pick to pick. 0.015 / 0.02 / "
                           "0.03 m (fruit sigma 0.014 / 0.012 / 0.017 m) gave 2.86 cm 17.1 deg "
                           "/ 2.79 cm 15.0 deg / 3.57 cm 18.8 deg",
    "failed_seat_offset_m": "failed 9.8 cm: a failed grasp holds the fruit out at the "
                            "fingertips (the paper's first assumption, a power grasp with "
                            "the fruit against the palm, is what it says failed grasps "
                            "violate), a displacement that stays put over the window, so "
                            "the spring model still fits it (F depends on r_O - r_a only) "
                            "with r_O moved by it. 0 / 0.04-0.06 / 0.05-0.07 m gave failed "
                            "medians 3.9 / 8.5 / 9.1 cm, the MSE unchanged",
    "grasp_stiffness_failed_n_m": "failed 3.07 N^2: a fingertip hold is softer than a palm "
                                  "grasp; in series with the stem it bends the force's "
                                  "rise away from the model's. 200-450 / 200-500 / 250-550 "
                                  "N/m gave failed MSE 3.5 / 3.3 / 3.1 N^2",
    "slip_threshold_failed_n": "the paper: failed grasps reached 5 N before they failed, so "
                               "they slip only above it: 6-12 N. The reference dataset's "
                               "1-3 N slip inside the window gave 7.3 N^2 and 11.8 cm",
}
