"""A compression-only, lossy spring: the facemask path and the shell's compliance."""

import equinox as eqx
from jaxtyping import Array, ArrayLike, Float

from .._smooth import soft_ramp
from .fields import parameter
from .pads.crush import CONTACT_ONSET_M, unloading_factor


class LossySpring(eqx.Module):
    """``F = k soft_ramp(s) * unloading(rate, r)`` [N] at compression ``s`` [m]: elastic
    stiffness ``k`` [N/m] while loading, a share ``r`` of it returned while unloading
    (the gap is the energy lost). Zero in tension, C1 at first contact.

    Used for the facemask bars and chinstrap (the load path that bypasses the absorber)
    and for the ram cap plus shell bending in series with the pad. Parameter values are
    assumed or calibrated; see ``helmetopt/data/nfl_test_matrix.toml``.

    Unloading (rate < 0): ``r k s``, i.e. ``r`` of the stored energy comes back and a
    mass on this spring alone rebounds with restitution ~ ``sqrt(r)``. There is no
    default ``r``; the data file's values are ASSUMED, none measured: shell 0.5 (the
    shell and ram cap bend almost elastically, the comfort padding in series is lossy;
    prior 0.3-0.8), facemask 0.3 (steel bars nearly elastic, coating and chinstrap
    lossy; prior 0.2-0.7).
    """

    stiffness_N_m: Float[Array, ""] = parameter()
    return_fraction: Float[Array, ""] = parameter()

    def force_N(self, stroke_m: ArrayLike, stroke_rate_m_s: ArrayLike) -> Float[Array, ""]:
        """Spring force [N] (>= 0) at this compression [m] and compression rate [m/s]."""
        spring = self.stiffness_N_m * soft_ramp(stroke_m, CONTACT_ONSET_M)
        return spring * unloading_factor(stroke_rate_m_s, self.return_fraction)
