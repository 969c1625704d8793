"""Physical and protocol constants used across helmetopt (one home for each fact)."""

STANDARD_GRAVITY_M_S2 = 9.80665
"""Standard gravity [m/s^2]: injury metrics express accelerations in g."""

PAPER_SPEEDS_M_S = (5.5, 7.4, 9.3)
"""The paper's impact speeds [m/s], those of the NFL linear-impactor protocol (docs/model.md section 5)."""

AP_SKULL_MASS_KG = 0.45
LR_SKULL_MASS_KG = 0.25
BRAIN_MASS_KG = 4.09
"""THIM's skull mass for front/back (A-P) and side (L-R) impacts and its brain mass [kg]
(the paper, after Willinger et al.; docs/model.md section 2)."""
