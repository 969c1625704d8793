"""Compiled adaptive drops that several test files share (one pytest-xdist worker runs
them, tests/conftest.py's SHARED_COMPILES): the tight reference drop the fixed-step
solver is checked against, which the energy balance reads too, and the rigid head on
the constant-force damper."""

import equinox as eqx
import jax.numpy as jnp

from helmetopt.scenarios.drop import REPORTING_DROP_SETTINGS

TIGHT_DROP_SOLVER = REPORTING_DROP_SETTINGS._replace(rtol=1e-10, atol=1e-13).solver()
"""The reporting drop's solver ten times tighter: errors far below the fixed-step
solver's 0.1 % budget and the energy balance's 1e-6."""

_simulate = eqx.filter_jit(lambda impact, speed_m_s: impact.simulate(speed_m_s))


def simulate(impact, speed_m_s):
    """``impact.simulate(speed_m_s)``, one compile per drop structure and solver for
    every speed and parameter value: the speed goes in as a float64 array (a Python
    float would be a static argument, compiled once per value, and a weakly typed array
    another program)."""
    return _simulate(impact, jnp.asarray(speed_m_s, dtype=float))
