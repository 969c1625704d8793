"""The paper's pad drop test (Fig. 7; docs/model.md section 4): a piece of helmet pad on a
5 kg mass dropped onto a rigid force plate from 50, 100 and 150 cm (~3.2, 4.2,
5.5 m/s). The piece's area and stroke are ASSUMED (the paper does not dimension them).
"""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp

from ..models.head import RigidHead
from ..models.pads import AbstractPad, FluidDamper, PadChoice
from .drop import PAD_PIECE_DROP_SETTINGS, DropImpact, DropSummary, summarise
from .helmets import HELMETS, single_pad

DROP_MASS_KG = 5.0
"""Dropped mass [kg] (paper)."""
DROP_SPEEDS_M_S = (3.2, 4.2, 5.5)
"""Impact speeds [m/s] of the 50/100/150 cm drops (paper)."""
DROP_PIECE_AREA_M2 = 3.6e-3
"""ASSUMED: a 60 x 60 mm piece cut from the side of a helmet."""
DROP_PIECE_STROKE_M = 0.035
"""ASSUMED: usable crush of that piece, within the helmet's 35-40 mm."""


def drop_pad(name: str):
    """The drop-test piece of helmet ``name``; the liquid piece is the closed-form
    constant-force damper for the 5 kg mass."""
    if name == "liquid":
        return FluidDamper.constant_force(DROP_MASS_KG, DROP_PIECE_STROKE_M)
    return single_pad(name, DROP_PIECE_AREA_M2, DROP_PIECE_STROKE_M)


def built_in_pad_choice(pad: AbstractPad) -> AbstractPad:
    """``pad`` as the option of its kind in a :class:`~helmetopt.models.pads.PadChoice`
    of every helmet's drop-test piece (:func:`drop_pad`), so that one compiled drop
    serves every built-in and fitted pad, each at its own parameters (the other options
    only fill their slots; each option's force is computed, the chosen one returned). A
    pad of no helmet's structure (a design's knot damper) is returned as it is."""
    options = [drop_pad(name) for name in HELMETS]
    structure = jax.tree.structure(pad)
    for k, option in enumerate(options):
        if jax.tree.structure(option) == structure:
            options[k] = pad
            return PadChoice(tuple(options), k)
    return pad


def drop_pad_choice(name: str) -> PadChoice:
    """The drop-test piece of helmet ``name`` (:func:`drop_pad`) as its option in
    :func:`built_in_pad_choice`: one structure for every helmet, so one compiled pad
    drop serves them all."""
    return built_in_pad_choice(drop_pad(name))


def constant_force_level_N(speed_m_s: float) -> float:
    """The ideal constant force ``m v0^2 / (2 D)`` [N] that stops the mass in the stroke."""
    return DROP_MASS_KG * speed_m_s**2 / (2.0 * DROP_PIECE_STROKE_M)


@eqx.filter_jit
def _drop_summary(impact: DropImpact, speed_m_s) -> DropSummary:
    return summarise(impact.simulate(speed_m_s))


def pad_piece_drop(pad, num_samples: int = PAD_PIECE_DROP_SETTINGS.num_samples) -> DropImpact:
    """The 5 kg mass carrying ``pad`` (see :func:`drop_pad`) onto the force plate."""
    return DropImpact(
        RigidHead(DROP_MASS_KG), pad, solver=PAD_PIECE_DROP_SETTINGS._replace(num_samples=num_samples).solver()
    )


def simulate_pad_drop(pad, speed_m_s: float, num_samples: int = PAD_PIECE_DROP_SETTINGS.num_samples) -> DropSummary:
    """Drop the 5 kg mass carrying ``pad`` (see :func:`drop_pad`) at ``speed_m_s`` [m/s]."""
    impact = pad_piece_drop(pad, num_samples)
    return _drop_summary(impact, jnp.asarray(speed_m_s, dtype=float))


def pad_drop_restitution(
    names: Sequence[str] = HELMETS, speeds_m_s: Sequence[float] = DROP_SPEEDS_M_S
) -> dict[str, tuple[float, ...]]:
    """Coefficient of restitution [-] of each pad technology's drop-test piece (see
    :func:`drop_pad`) at each impact speed [m/s]: ``{name: (e at speeds_m_s[0], ...)}``.

    ``e`` is the mass's rebound speed over its impact speed, taken when the mass leaves
    the pad, or 0.5 s after it stopped if it never does (the liquid piece: it returns
    no force, so e = 0). No gravity during contact (see
    :mod:`helmetopt.scenarios.drop`). Raises RuntimeError for a drop that failed.
    """
    result = {}
    for name in names:
        pad = drop_pad_choice(name)  # one compiled drop for every helmet
        values = []
        for speed in speeds_m_s:
            summary = simulate_pad_drop(pad, speed, num_samples=256)
            if not (bool(summary.solver_succeeded) and bool(summary.impact_ended)) or not jnp.isfinite(
                summary.restitution
            ):
                raise RuntimeError(f"pad drop of {name!r} at {speed} m/s failed; no restitution")
            values.append(float(summary.restitution))
        result[name] = tuple(values)
    return result
