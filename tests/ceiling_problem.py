"""The thinnest-damper problem shared by the constraint and Pareto tests (one compiled
step, tests/conftest.py SHARED_COMPILES): a rigid Hybrid III head dropped at 5.5 and
7.4 m/s, a 5-knot damper, the stroke minimised under a peak-force ceiling F. No damper
stops the head within D under a lower peak force than the energy bound
``F D >= M v^2 / 2`` at the fastest speed."""

from pathlib import Path

from helmetopt.models.head import HYBRID_III_HEAD_MASS_KG

SPEEDS_M_S = (5.5, 7.4)
MIN_STROKE_M, MAX_STROKE_M = 0.020, 0.060


def energy_bound_force_N(stroke_m: float) -> float:
    """The least peak force [N] that stops the head from the fastest speed within ``stroke_m``."""
    return HYBRID_III_HEAD_MASS_KG * max(SPEEDS_M_S) ** 2 / (2 * stroke_m)


def energy_bound_stroke_m(force_N: float) -> float:
    """The least stroke [m] that stops the head from the fastest speed under ``force_N``."""
    return HYBRID_III_HEAD_MASS_KG * max(SPEEDS_M_S) ** 2 / (2 * force_N)


def ceiling_config(folder: Path, peak_force_max_N: float, iterations: int) -> Path:
    """The problem as an ``optimize``/``pareto`` config file in ``folder``."""
    path = folder / f"constrained_{iterations}.toml"
    path.write_text(
        f"""
[scenario]
kind = "drop"
head = "rigid"
speeds_m_s = {list(SPEEDS_M_S)}
num_samples = 256
[design]
num_knots = 5
min_stroke_m = {MIN_STROKE_M}
max_stroke_m = {MAX_STROKE_M}
[objective]
terms = {{stroke = 1.0}}
[constraints]
peak_force_max_N = {peak_force_max_N}
[optimizer]
adam_iterations = {iterations}
learning_rate = 0.05
warmup_iterations = 5
final_learning_fraction = 0.3
multiplier_every = 5
log_every = 20
[output]
plots = false
checkpoint = false
"""
    )
    return path
