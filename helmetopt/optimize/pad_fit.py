"""Fit a pad model's parameters to measured drop tests by gradient descent.

Each test comes as arrays (:class:`ForceSamples`; ``helmetopt.io.drop_csv`` makes them
from a CSV with ``DropRecord.force_samples()``). The stroke and stroke rate are
fed to the pad's force law; the model force goes through the test's own low-pass
filter (so the 300 Hz filter's smearing of a fast rise biases neither side) and the
chosen parameters minimise the normalised squared force error over all records. A
direct regression on the force law: no re-simulation, the measured kinematics are used
as they are. Chosen parameters must be
positive: they are optimised as logarithms (docs/model.md section 9: no bounded L-BFGS).
Adam warms up, L-BFGS with a zoom line search finishes.
"""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import optax
from jaxtyping import Array, Float

from .._validate import InputError
from ..metrics.filters import butterworth_lowpass
from ..models.fields import parameter
from ..models.pads.base import AbstractPad, replace_parameters


class ForceSamples(eqx.Module):
    """One measured test as arrays at the same instants: the pad's stroke [m], stroke
    rate [m/s] and force [N], and the zero-phase Butterworth low-pass the force went
    through (sample rate [Hz], cutoff [Hz], even order), which the model force is put
    through too before the two are compared."""

    stroke_m: Float[Array, " t"] = parameter()
    stroke_rate_m_s: Float[Array, " t"] = parameter()
    force_N: Float[Array, " t"] = parameter()
    sample_rate_hz: Float[Array, ""] = parameter()
    cutoff_hz: float = eqx.field(static=True, converter=float)
    filter_order: int = eqx.field(static=True, default=4)

    def filtered(self, signal: Float[Array, " t"]) -> Float[Array, " t"]:
        """``signal`` through the same low-pass as the measured force."""
        return butterworth_lowpass(signal, self.sample_rate_hz, self.cutoff_hz, self.filter_order)


class PadFit(eqx.Module):
    """The fitted pad, the fitted values by name and the final normalised loss [-]."""

    pad: AbstractPad
    values: dict[str, Float[Array, ""]]
    loss: Float[Array, ""]


def _with(pad: AbstractPad, names: Sequence[str], log_values: Float[Array, " k"]) -> AbstractPad:
    return replace_parameters(pad, dict(zip(names, jnp.exp(log_values))))


@eqx.filter_jit
def model_force_N(pad: AbstractPad, record) -> Float[Array, " t"]:
    """The pad's force [N] at a test's stroke and stroke rate, through the test's own
    low-pass (``record``: :class:`ForceSamples`, or a record with the same fields and
    ``filtered``)."""
    return record.filtered(jax.vmap(pad.force_N)(record.stroke_m, record.stroke_rate_m_s))


@eqx.filter_jit
def force_error(pad: AbstractPad, records: Sequence[ForceSamples]) -> Float[Array, ""]:
    """``sum (filter(F_model) - F)^2 / sum F^2`` over every sample of every test (one
    compiled program per pad law and record shapes)."""
    squared, scale = 0.0, 0.0
    for record in records:
        model = model_force_N(pad, record)
        squared = squared + jnp.sum((model - record.force_N) ** 2)
        scale = scale + jnp.sum(record.force_N**2)
    return squared / scale


# The fit's programs take the pad and the records as arguments (closed over, they would be
# constants of a program compiled afresh by every fit), so that fits of one pad law to
# records of the same shapes share their compiles.


def _loss(log_values, pad, names, records):
    return force_error(_with(pad, names, log_values), records)


@eqx.filter_jit
def _adam_step(x, state, pad, names, records, learning_rate):
    _, grad = jax.value_and_grad(_loss)(x, pad, names, records)
    updates, state = optax.adam(learning_rate).update(grad, state, x)
    return optax.apply_updates(x, updates), state


@eqx.filter_jit
def _lbfgs_step(x, state, pad, names, records):
    def loss(log_values):
        return _loss(log_values, pad, names, records)

    value, grad = optax.value_and_grad_from_state(loss)(x, state=state)
    updates, state = optax.lbfgs().update(grad, state, x, value=value, grad=grad, value_fn=loss)
    return optax.apply_updates(x, updates), state


def fit_pad(
    pad: AbstractPad,
    records: Sequence[ForceSamples],
    parameters: Sequence[str],
    adam_steps: int = 200,
    lbfgs_steps: int = 200,
    learning_rate: float = 0.05,
) -> PadFit:
    """Fit ``parameters`` (names of positive scalar fields of ``pad``) to the tests,
    starting from the pad's current values."""
    for record in records:
        if not isinstance(record, ForceSamples):
            raise InputError(
                f"fit_pad takes ForceSamples, got {type(record).__name__}; "
                "a DropRecord gives them with .force_samples()"
            )
    for name in parameters:
        if not hasattr(pad, name):
            raise InputError(f"{type(pad).__name__} has no parameter {name!r}")
    names = tuple(parameters)
    records = list(records)
    x0 = jnp.log(jnp.stack([jnp.asarray(getattr(pad, name), dtype=float) for name in names]))

    x, state = x0, optax.adam(learning_rate).init(x0)
    for _ in range(adam_steps):
        x, state = _adam_step(x, state, pad, names, records, learning_rate)

    state = optax.lbfgs().init(x)
    for _ in range(lbfgs_steps):
        x, state = _lbfgs_step(x, state, pad, names, records)
    fitted = _with(pad, names, x)
    return PadFit(fitted, {name: jnp.exp(value) for name, value in zip(names, x)}, force_error(fitted, records))
