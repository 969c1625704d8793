"""The facemask / chinstrap load path that bypasses the helmet's absorber."""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._smooth import soft_ramp
from .pads.crush import CONTACT_ONSET_M, unloading_factor


class FacemaskPath(eqx.Module):
    """Facemask bars and chinstrap as one stiff, lossy spring between ram and head:
    ``F = k soft_ramp(s) * unloading(rate, r)`` [N] at stroke ``s`` [m].

    A steel-wire, polymer-coated cage deflects elastically and hands the ram's load to
    the chin and face through the straps; the return fraction ``r`` < 1 stands for the
    coating and strap losses. Both parameters are assumed (no published facemask
    stiffness was found) and calibrated with the test matrix; see the data file.
    """

    stiffness_N_m: Float[Array, ""]
    return_fraction: Float[Array, ""]

    def __init__(self, stiffness_N_m: ArrayLike, return_fraction: ArrayLike):
        self.stiffness_N_m = jnp.asarray(stiffness_N_m, dtype=float)
        self.return_fraction = jnp.asarray(return_fraction, dtype=float)

    def force_N(self, stroke_m: ArrayLike, stroke_rate_m_s: ArrayLike) -> Float[Array, ""]:
        """Facemask force [N] (>= 0) at this stroke [m] and stroke rate [m/s]."""
        spring = self.stiffness_N_m * soft_ramp(stroke_m, CONTACT_ONSET_M)
        return spring * unloading_factor(stroke_rate_m_s, self.return_fraction)
