"""The pad interface and the bottoming-out contact shared by every pad."""

import abc
from collections.abc import Mapping

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from ..._smooth import soft_ramp
from ..fields import parameter


class AbstractPad(eqx.Module):
    """An energy absorber loaded along its axis, compression only.

    ``force_N(stroke, rate)`` is the pad's own force [N] (>= 0, pushing the head back)
    at stroke [m] (0 = first contact) and stroke rate [m/s] (> 0 = compressing).
    It excludes bottoming out: :class:`BottomingContact` adds that past ``max_stroke_m``.
    """

    max_stroke_m: eqx.AbstractVar[Float[Array, ""]]

    @abc.abstractmethod
    def force_N(self, stroke_m: ArrayLike, stroke_rate_m_s: ArrayLike) -> Float[Array, ""]:
        """Pad force [N] at this stroke [m] and stroke rate [m/s]."""


def pad_bottomed_out(
    stroke_used_m: ArrayLike, max_stroke_m: ArrayLike, onset_allowance_m: ArrayLike
) -> Bool[Array, "*n"]:
    """Whether a pad bottomed out: the stroke used [m] went past the pad's stroke
    ``max_stroke_m`` [m] by more than ``onset_allowance_m`` [m].

    The onset allowance is how far the head may press into the end stop
    (:class:`BottomingContact`) and still count as only touching it. A scenario whose heads
    end a few micrometres past the stroke with the end stop carrying little passes the
    contact's onset width ``w``, where it carries ``k w / 2``; one that must flag any use
    of the end stop passes 0 (docs/model.md section 3 says which scenario does which, and why).
    """
    return stroke_used_m > max_stroke_m + onset_allowance_m


class BottomingContact(eqx.Module):
    """Smooth, very stiff contact once the pad is crushed past its stroke.

    ``F = k p^2 / (p + w)`` for penetration ``p > 0`` past the stroke, else 0: zero force
    and slope at onset (C1, no kink for the adaptive solver), stiffness ``k`` [N/m] once
    ``p >> w`` [m]. Elastic, so a bottomed head rebounds instead of stopping forever.
    """

    stiffness_N_m: Float[Array, ""] = parameter(1.0e8)
    onset_width_m: Float[Array, ""] = parameter(2.0e-4)

    def force_N(self, penetration_m: ArrayLike) -> Float[Array, ""]:
        """Contact force [N] at this penetration [m] past the pad's stroke."""
        return self.stiffness_N_m * soft_ramp(penetration_m, self.onset_width_m)


def replace_parameters(pad: AbstractPad, values: Mapping[str, ArrayLike]) -> AbstractPad:
    """``pad`` with the scalar parameters named in ``values`` set to those values (in the
    fields' own units): how a fitted pad is made from its technology's pad."""
    names = list(values)
    return eqx.tree_at(
        lambda p: [getattr(p, name) for name in names], pad, [jnp.asarray(values[name], dtype=float) for name in names]
    )
