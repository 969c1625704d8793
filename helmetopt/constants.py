"""Physical and protocol constants used across helmetopt (one home for each fact)."""

STANDARD_GRAVITY_M_S2 = 9.80665
"""Standard gravity [m/s^2]: injury metrics express accelerations in g."""

J211_CLASSES = (60, 180, 600, 1000)
"""The channel frequency classes SAE J211/1 defines (PUBLISHED)."""

PAPER_SPEEDS_M_S = (5.5, 7.4, 9.3)
"""The paper's impact speeds [m/s], those of the NFL linear-impactor protocol (docs/model.md section 5)."""

AP_SKULL_MASS_KG = 0.45
LR_SKULL_MASS_KG = 0.25
BRAIN_MASS_KG = 4.09
"""THIM's skull mass for front/back (A-P) and side (L-R) impacts and its brain mass [kg]
(the paper, after Willinger et al.; docs/model.md section 2)."""

HYBRID_III_HEAD_MASS_KG = 4.54
"""Hybrid III 50th-percentile head mass [kg]; equals THIM's A-P skull plus brain,
0.45 + 4.09 kg (paper)."""

HEADS = {
    "rigid": f"rigid {HYBRID_III_HEAD_MASS_KG} kg head (Hybrid III 50th), or a given mass",
    "thim-ap": f"THIM, front/back masses {AP_SKULL_MASS_KG} + {BRAIN_MASS_KG} kg",
    "thim-lr": f"THIM, side masses {LR_SKULL_MASS_KG} + {BRAIN_MASS_KG} kg",
}
"""The head models by name (the CLI's ``--head`` and the config's ``[scenario] head``),
each with a one-line description; :func:`helmetopt.models.head.build_head` builds them.
Here, not in the models, so that the command line can list them without importing JAX."""

HELMETS = ("foam", "cone", "air", "beam", "liquid")
"""The helmets by name, in the paper's order (the CLI's ``--helmet``);
:data:`helmetopt.scenarios.helmets.PAD_BUILDERS` builds their pads. Here, not in the
scenarios, so that the command line can check a name without importing JAX."""

IMPACT_MODELS = ("planar", "3d")
"""The impactor models by name, as ``--model`` takes them (the first is the default;
:mod:`helmetopt.scenarios.impact_models` evaluates them). Here, so that the command
line lists them without importing JAX."""

TRAINING_SOLVERS_3D = ("rk4", "tsit5")
"""The solvers the optimiser may differentiate the 3-D model with, as ``[scenario]
solver_3d`` names them (the first is the default;
:data:`helmetopt.scenarios.impactor3d_score.TRAINING_SOLVERS_3D` builds them)."""
