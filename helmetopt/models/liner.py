"""A helmet liner as pad elements between the head and the shell (docs/model.md section 16).

Element ``k`` joins a head-fixed point ``r_k`` on the head surface to the shell point
that lay on it at fit; its law is written in the shell's axes, with the element's axis
``n_k`` (outward surface normal, shell-fixed). With ``d`` the head point minus the shell
point in shell axes (zero at fit)::

    s = n . d                 stroke: the head pressing outwards into the liner
    u = d - s n               shear deflection
    f_head = -(F_n n + F_t)   F_n = g(s) F_pad(s, ds/dt) + F_bottom(s - D),
                              F_t = k_t u + c_t du/dt

``g`` is 1 for ``s >= 0`` and falls C1 to 0 over ``CONTACT_GAP_WIDTH_M`` of opening
gap: an element engages when the geometry presses it, never by assignment, and a
damper the head has left carries nothing until the head comes back. The shear law is
linear viscoelastic and acts at every element (ASSUMED: the comfort liner is fitted
to the head and sheared with it). The law's power is ``F_n ds/dt + F_t . du/dt``.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .fields import parameter
from .pads.base import AbstractPad, BottomingContact

CONTACT_GAP_WIDTH_M = 2.0e-4
"""Opening gap [m] over which an element's normal law lets go: the pads' own contact
onset width, small against the 35-40 mm stroke."""


def engagement(stroke_m: Float[Array, "*n"]) -> Float[Array, "*n"]:
    """``g(s)``: 1 for ``s >= 0``, ``3 u^2 - 2 u^3`` with ``u = 1 + s / w`` down to 0 at
    ``s = -w`` (C1 at both ends)."""
    u = jnp.clip(1.0 + stroke_m / CONTACT_GAP_WIDTH_M, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def ellipsoid_points(
    semi_axes_m: Float[Array, " 3"], centre_m: Float[Array, " 3"], directions: Float[Array, "n 3"]
) -> tuple[Float[Array, "n 3"], Float[Array, "n 3"]]:
    """Points [m] where rays from ``centre_m`` along ``directions`` leave the ellipsoid,
    and the unit outward normals there."""
    directions = directions / jnp.linalg.norm(directions, axis=-1, keepdims=True)
    reach = 1.0 / jnp.sqrt(jnp.sum((directions / semi_axes_m) ** 2, axis=-1, keepdims=True))
    relative = reach * directions
    normals = relative / semi_axes_m**2
    return centre_m + relative, normals / jnp.linalg.norm(normals, axis=-1, keepdims=True)


class LinerElements(eqx.Module):
    """The elements: head points [m] from the head CG and axes in head axes at fit
    (``n x 3``), the normal law of each (one :class:`AbstractPad` whose array leaves
    lead with the element axis), the end stop, and the shear law [N/m, N s/m]."""

    head_points_m: Float[Array, "n 3"] = parameter()
    normals: Float[Array, "n 3"] = parameter()
    pads: AbstractPad
    shear_stiffness_N_m: Float[Array, "*n"] = parameter()
    shear_damping_N_s_m: Float[Array, "*n"] = parameter()
    bottoming: BottomingContact = eqx.field(default_factory=BottomingContact)

    @property
    def num_elements(self) -> int:
        return self.head_points_m.shape[0]

    def forces(
        self, deflection_m: Float[Array, "n 3"], rate_m_s: Float[Array, "n 3"]
    ) -> tuple[Float[Array, "n 3"], Float[Array, " n"], Float[Array, " n"], Float[Array, " n"]]:
        """Per element, from ``d`` and ``dd/dt`` in shell axes: the force on the head in
        shell axes [N], the power taken by the element [W], its stroke [m] and normal
        force [N]."""
        n = self.normals
        stroke = jnp.sum(n * deflection_m, axis=-1)
        stroke_rate = jnp.sum(n * rate_m_s, axis=-1)
        shear = deflection_m - stroke[:, None] * n
        shear_rate = rate_m_s - stroke_rate[:, None] * n
        pad_static = eqx.filter(self.pads, eqx.is_array, inverse=True)

        def pad_force(pad_leaves, s, v):
            pad = eqx.combine(pad_leaves, pad_static)
            return engagement(s) * pad.force_N(s, v) + self.bottoming.force_N(s - pad.max_stroke_m)

        normal = jax.vmap(pad_force)(eqx.filter(self.pads, eqx.is_array), stroke, stroke_rate)
        k_t = jnp.broadcast_to(self.shear_stiffness_N_m, stroke.shape)[:, None]
        c_t = jnp.broadcast_to(self.shear_damping_N_s_m, stroke.shape)[:, None]
        tangential = k_t * shear + c_t * shear_rate
        force_on_head = -(normal[:, None] * n + tangential)
        power = normal * stroke_rate + jnp.sum(tangential * shear_rate, axis=-1)
        return force_on_head, power, stroke, normal

    def shear_energy_J(self, deflection_m: Float[Array, "n 3"]) -> Float[Array, ""]:
        """Elastic energy [J] in the shear springs (part of the contact work)."""
        stroke = jnp.sum(self.normals * deflection_m, axis=-1)
        shear = deflection_m - stroke[:, None] * self.normals
        k_t = jnp.broadcast_to(self.shear_stiffness_N_m, stroke.shape)
        return 0.5 * jnp.sum(k_t * jnp.sum(shear**2, axis=-1))
