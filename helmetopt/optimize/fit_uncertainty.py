"""Standard errors and correlations of fitted pad parameters, from the Gauss-Newton
approximation at the optimum: ``cov = s^2 (J^T J)^-1``.

``J`` is the Jacobian of the force residuals (model through the record's low-pass, minus
the measured force, each record scaled as in :func:`~helmetopt.optimize.pad_fit.force_error`)
with respect to the logarithms of the parameters, and ``s^2`` the residual variance per
sample. The low-pass makes neighbouring residuals correlated: only about
``2 f_cutoff / f_sample`` of the samples are independent, so the covariance is divided
by that fraction (capped at 1). Standard errors of the parameters themselves follow
from those of their logarithms (``se(p) = p se(log p)``).

The errors describe the scatter the force's noise leaves; they do not hold a bias of the
measured stroke (integrated twice from the deceleration, it drifts most in the last
millimetres), so a parameter that only the end of the stroke shows, such as foam
densification, can sit several of its standard errors from the truth.
"""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .pad_fit import ForceSamples, PadFit, _with, model_force_N

UNIDENTIFIABLE_CORRELATION = 0.95
"""Pairs correlated beyond this are reported as nearly unidentifiable from the data."""


class FitUncertainty(eqx.Module):
    """Per parameter (in ``names`` order): standard error [its unit] and relative
    standard error [-]; ``correlation`` [k, k] between the parameters' estimates."""

    names: tuple[str, ...] = eqx.field(static=True)
    standard_error: np.ndarray
    relative_error: np.ndarray
    correlation: np.ndarray

    def unidentifiable_pairs(self, limit: float = UNIDENTIFIABLE_CORRELATION) -> list[tuple[str, str, float]]:
        """``(a, b, r)`` for every pair with ``|r| > limit``."""
        k = len(self.names)
        return [
            (self.names[i], self.names[j], float(self.correlation[i, j]))
            for i in range(k)
            for j in range(i + 1, k)
            if abs(self.correlation[i, j]) > limit
        ]


def _residuals(pad, records: Sequence[ForceSamples]):
    parts = []
    for record in records:
        model = model_force_N(pad, record)
        parts.append((model - record.force_N) / jnp.sqrt(jnp.sum(record.force_N**2)))
    return jnp.concatenate(parts)


@eqx.filter_jit
def _residuals_and_jacobian(log_values, pad, names, records):
    """The residuals and their Jacobian in the log-parameters, from one forward-mode
    pass: one program per pad law and record shapes (the pad and records are
    arguments, not constants)."""

    def residuals(x):
        r = _residuals(_with(pad, names, x), records)
        return r, r

    jacobian, r = jax.jacfwd(residuals, has_aux=True)(log_values)
    return r, jacobian


def fit_uncertainty(fit: PadFit, records: Sequence[ForceSamples]) -> FitUncertainty:
    """The uncertainty of ``fit`` (from :func:`~helmetopt.optimize.pad_fit.fit_pad`) on
    the records it was fitted to."""
    names = tuple(fit.values)
    log_values = jnp.log(jnp.stack([fit.values[name] for name in names]))
    residuals, jacobian = _residuals_and_jacobian(log_values, fit.pad, names, list(records))
    r, jacobian = np.asarray(residuals), np.asarray(jacobian)
    samples, k = jacobian.shape
    independent = np.mean([min(1.0, 2.0 * rec.cutoff_hz / float(rec.sample_rate_hz)) for rec in records])
    variance = float(r @ r) / max(samples - k, 1)
    covariance = variance / independent * np.linalg.pinv(jacobian.T @ jacobian)
    log_error = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    values = np.exp(np.asarray(log_values))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = covariance / np.outer(log_error, log_error)
    return FitUncertainty(names, values * log_error, log_error, correlation)
