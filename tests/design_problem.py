"""A small drop-scenario design problem shared by the design tests (one compile).

Its shapes and static settings are the closed-form check's (tests/test_design_closed_form.py:
10 knots, the worst smooth peak over the speeds, the reporting tolerances, 256 samples), so
that check and these tests run one compiled step (tests/conftest.py SHARED_COMPILES)."""

import numpy as np

from helmetopt.models.head import RigidHead
from helmetopt.models.pads.fluid import DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2
from helmetopt.models.pads.orifice import default_knot_fractions
from helmetopt.optimize.batches import DropBatch
from helmetopt.optimize.constraints import DesignConstraints
from helmetopt.optimize.loop import OptimizerSettings, design_metrics
from helmetopt.optimize.objectives import DesignObjective, Worst
from helmetopt.optimize.parameters import DamperDesign, trainable_filter

MASS_KG = 4.54
NUM_KNOTS = 10


def small_problem(stroke_bounds_m=(0.035, 0.040)):
    """Rigid head at 5.5/7.4/9.3 m/s, 10 knots, the worst peak force plus a stroke penalty."""
    batch = DropBatch(RigidHead(MASS_KG), num_samples=256, rtol=1e-9, atol=1e-12, peak_sharpness=20.0)
    fractions = default_knot_fractions(NUM_KNOTS)
    areas = 6e-5 * np.exp(-1.0 * fractions)
    areas[-1] = 2e-6
    stroke = 0.5 * sum(stroke_bounds_m)
    design = DamperDesign.from_knot_areas(
        fractions, areas, DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2, [stroke], stroke_bounds_m, [0]
    )
    spec = trainable_filter(design, ("schedule", "area_scale", "stroke"))
    objective = DesignObjective({"peak_force": 1.0, "stroke": 0.1}, np.ones(3), Worst())
    objective = objective.calibrated(design_metrics(design, spec, objective, DesignConstraints(), batch), design, batch)
    return design, spec, objective, batch


SETTINGS = OptimizerSettings(
    adam_iterations=8, learning_rate=0.05, warmup_iterations=2, log_every=1, checkpoint_every=3
)
