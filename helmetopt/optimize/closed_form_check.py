"""Closed-form check of an optimised design: a rigid head on the drop scenario should
get the constant force ``M v0^2 / (2D)`` over its whole stroke at every speed, which the
orifice ``A_o(s) = sqrt(2 k_h (D - s) / M)`` gives (paper eq. 7; docs/model.md section 3).

The check is a design study like any other: :func:`closed_form_settings` gives its
settings, :func:`~helmetopt.optimize.study.run_study` or
:func:`~helmetopt.optimize.problem.build_problem` runs them, and
:func:`constant_force_errors` measures how far the result is from the closed form."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..models.head import RigidHead
from ..scenarios.drop import REPORTING_DROP_SETTINGS
from ..scenarios.settings import ScenarioSettings
from .batches import DropBatch
from .loop import OptimizerSettings
from .parameters import DamperDesign
from .settings import DesignSettings, ObjectiveSettings, OutputSettings, StudySettings

STROKE_M = 0.04
"""Fixed stroke D [m] of the closed-form check."""


def closed_form_settings(
    knots: int, iterations: int, sharpness: float = 200.0, learning_rate: float = 0.05, num_samples: int = 512
) -> StudySettings:
    """The check's study: rigid 4.54 kg head, drop at 5.5/7.4/9.3 m/s, fixed D,
    objective the worst smooth peak force over the speeds, no stroke penalty, start from
    a near-constant orifice (log area falling by ``taper = 1`` over the stroke)."""
    return StudySettings(
        scenario=ScenarioSettings(
            kind="drop",
            head="rigid",
            num_samples=int(num_samples),
            # The check compares against a closed form: the reporting tolerances.
            rtol=REPORTING_DROP_SETTINGS.rtol,
            atol=REPORTING_DROP_SETTINGS.atol,
            peak_sharpness=float(sharpness),
        ),
        design=DesignSettings(
            num_knots=int(knots),
            initial="near_constant",
            taper=1.0,
            min_stroke_m=STROKE_M,
            max_stroke_m=STROKE_M,
            initial_stroke_m=STROKE_M,
            train=("schedule", "area_scale"),
        ),
        objective=ObjectiveSettings(terms={"peak_force": 1.0}, aggregate="worst"),
        optimizer=OptimizerSettings(
            adam_iterations=int(iterations),
            learning_rate=float(learning_rate),
            warmup_iterations=5,
            final_learning_fraction=0.1,
            patience=10**6,
            log_every=25,
        ),
        output=OutputSettings(checkpoint=False),
    )


def constant_force_errors(design: DamperDesign, batch: DropBatch, window=(0.1, 0.9)) -> dict:
    """Per speed: ``flatness`` = (max - min) / mean of the force over the stroke
    ``window`` (fractions of D) during the impact, ``peak_ratio`` = exact peak force over
    ``M v0^2 / (2D)``; and ``schedule_ratio`` = knot areas over the closed form
    ``sqrt(2 k_h (D - s) / M)`` (all but the floor knot), normalised by its first."""
    if not isinstance(batch.head, RigidHead):
        raise ValueError("the closed-form check needs a rigid head")
    pads = design.pads(batch.location_index)
    trajectories = eqx.filter_jit(batch.trajectories)(pads)
    stroke_m = float(design.max_stroke_m()[0])
    mass = float(batch.head.mass_kg)
    flatness, peak_ratio = [], []
    for t, speed in enumerate(np.asarray(batch.speed_m_s)):
        stroke = np.asarray(trajectories.stroke_m[t])
        force = np.asarray(trajectories.force_N[t])
        during = np.asarray(trajectories.time_s[t]) <= float(trajectories.impact_duration_s[t])
        inside = during & (stroke >= window[0] * stroke_m) & (stroke <= window[1] * stroke_m)
        flatness.append(float((force[inside].max() - force[inside].min()) / force[inside].mean()))
        peak_ratio.append(float(force.max() / (mass * speed**2 / (2 * stroke_m))))
    fractions = np.asarray(design.knot_fractions)[:-1]
    areas = np.asarray(design.knot_areas_m2())[0, :-1]
    k_h = float(design.hydraulic_constant_N_s2_m2()[0])
    closed = np.sqrt(2 * k_h * stroke_m * (1 - fractions) / mass)
    ratio = areas / closed
    return {
        "speed_m_s": np.asarray(batch.speed_m_s).tolist(),
        "flatness": flatness,
        "peak_ratio": peak_ratio,
        "knot_fractions": fractions.tolist(),
        "schedule_ratio": (ratio / ratio[0]).tolist(),
        "stroke_used_m": np.asarray(jnp.max(trajectories.stroke_m, axis=1)).tolist(),
    }
