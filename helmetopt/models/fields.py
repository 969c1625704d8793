"""The one field idiom of helmetopt's models: physical parameters as float64 arrays."""

import dataclasses

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


def _float_array(value: ArrayLike) -> Float[Array, "..."]:
    return jnp.asarray(value, dtype=float)


def parameter(default=dataclasses.MISSING):
    """A model-parameter field stored as a float64 array (plain numbers convert on
    construction; pytree operations such as vmap bypass the conversion). Invariants go
    in the module's ``__check_init__``."""
    return eqx.field(converter=_float_array, default=default)
