"""One of several pads, chosen by an array: several pad laws in one compiled program."""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float, Int

from .base import AbstractPad


def _index_array(value: ArrayLike) -> Int[Array, "..."]:
    return jnp.asarray(value, dtype=int)


class PadChoice(AbstractPad):
    """The pad ``options[index]``: its force and its stroke.

    The pytree's structure holds every option and not the choice, which is an array, so
    one compiled program serves every choice (each option's force is computed where the
    index is batched, as under ``vmap``, and the chosen one kept: the same numbers as the
    option alone, for a few extra force evaluations per step). ``index`` outside
    ``[0, len(options))`` is clamped, as :func:`jax.lax.switch` does.
    """

    options: tuple[AbstractPad, ...]
    index: Int[Array, ""] = eqx.field(converter=_index_array)

    def __check_init__(self):
        if not self.options:
            raise ValueError("PadChoice needs at least one pad option")

    @property
    def max_stroke_m(self) -> Float[Array, ""]:
        strokes = jnp.stack([option.max_stroke_m for option in self.options])
        return strokes[jnp.clip(self.index, 0, len(self.options) - 1)]

    def force_N(self, stroke_m: ArrayLike, stroke_rate_m_s: ArrayLike) -> Float[Array, ""]:
        # The options go in as operands: a branch that closed over them (a bound method)
        # would be hashed by lax.switch, and their arrays may be tracers.
        branches = [_force_of(k) for k in range(len(self.options))]
        return jax.lax.switch(self.index, branches, self.options, stroke_m, stroke_rate_m_s)


def _force_of(k: int):
    def force_N(options, stroke_m, stroke_rate_m_s):
        return options[k].force_N(stroke_m, stroke_rate_m_s)

    return force_N
