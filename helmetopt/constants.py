"""Physical and protocol constants used across helmetopt (one home for each fact)."""

STANDARD_GRAVITY_M_S2 = 9.80665
"""Standard gravity [m/s^2]: injury metrics express accelerations in g."""
