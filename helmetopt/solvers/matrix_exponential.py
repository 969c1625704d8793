"""Matrix exponentials and the phi functions of linear propagators, by matrix products only.

Two scaling-and-squaring Taylor exponentials, for two uses:

- :func:`expm_fixed`: a fixed number of squarings, so that every member of a vmapped
  batch does the same work and reverse mode is a plain unrolled product; it refuses
  (NaN) norms past its accuracy limit. The fixed-step solver's propagators.
- :func:`expm_scaled`: squarings chosen from the norm (up to :data:`MAX_SQUARINGS`), for
  steps from microseconds to minutes. The THIM optimal control's exact ZOH steps, whose
  CasADi reference expands the same polynomial symbolically (same constants).

:func:`augmented_exponential` gives ``e^{tau A}``, ``tau phi1(tau A) B`` and
``tau phi2(tau A) B`` from one exponential of an augmented matrix. Only matrix products:
``jax.scipy.linalg.expm`` computes every Pade order and all capped squarings under
``vmap`` anyway, and its batched LU is a LAPACK call (docs/model.md section 9).
"""

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

FIXED_SQUARINGS = 20
FIXED_TAYLOR_DEGREE = 12
FIXED_NORM_LIMIT = 0.5
""":func:`expm_fixed`: a degree-12 Taylor polynomial of ``M / 2^20``, squared 20 times
(Higham, Functions of Matrices, 2008, sec. 10.3). The truncation error is below
``0.5^13 / 13! ~ 2e-14`` while ``||M / 2^20||_1 <= 0.5`` (norms to 5e5; the NFL matrix has
400-1700 at 50 us steps); beyond it the result is NaN, which the simulations report as
``solver_succeeded = False``. Squaring more often than a norm needs costs ~2^20 eps ~ 2e-10
in rounding, far below the step's error."""

TAYLOR_ORDER = 14
TAYLOR_NORM = 0.25
MAX_SQUARINGS = 24
""":func:`expm_scaled` (Moler and Van Loan, SIAM Rev. 45(1), 2003, method 3): order 14
after scaling to ``||M|| / 2^s <= 0.25`` (truncation error ~ 0.25^15 / 15!), at most 24
squarings: ``||M||_1 <= 4e6``, THIM steps of up to ~4 min. Every derivative pays for each
squaring, so the cap is no higher than the OCP needs."""


def expm_fixed(matrix: Float[Array, "m m"]) -> Float[Array, "m m"]:
    """``expm(matrix)`` with :data:`FIXED_SQUARINGS` squarings; NaN where
    ``||matrix||_1 > FIXED_NORM_LIMIT * 2^FIXED_SQUARINGS``."""
    scaled = matrix / 2.0**FIXED_SQUARINGS
    identity = jnp.eye(matrix.shape[0], dtype=matrix.dtype)
    result = identity
    for order in range(FIXED_TAYLOR_DEGREE, 0, -1):
        result = identity + scaled @ result / order
    for _ in range(FIXED_SQUARINGS):
        result = result @ result
    within_limit = jnp.max(jnp.sum(jnp.abs(scaled), axis=0)) <= FIXED_NORM_LIMIT
    return jnp.where(within_limit, result, jnp.nan)


def expm_scaled(matrix: Float[Array, "n n"]) -> Float[Array, "n n"]:
    """``expm(matrix)`` for ``||matrix||_1 <= TAYLOR_NORM * 2^MAX_SQUARINGS``, the
    squarings chosen from the norm (a fixed trip count, so it vmaps and differentiates
    in reverse mode)."""
    norm = jnp.max(jnp.sum(jnp.abs(matrix), axis=0))
    squarings = jnp.clip(jnp.ceil(jnp.log2(jnp.maximum(norm, 1e-300) / TAYLOR_NORM)), 0, MAX_SQUARINGS)
    scaled = matrix / 2.0**squarings
    term = result = jnp.eye(matrix.shape[0])
    for order in range(1, TAYLOR_ORDER + 1):
        term = term @ scaled / order
        result = result + term

    def square(index, current):
        return jnp.where(index < squarings, current @ current, current)

    return jax.lax.fori_loop(0, MAX_SQUARINGS, square, result)


def augmented_exponential(
    state_matrix: Float[Array, "n n"],
    impulse_matrix: Float[Array, "n k"],
    tau_s,
    with_phi2: bool,
    exponential: Callable[[Array], Array] = expm_fixed,
) -> tuple[Array, ...]:
    """``e^{tau A}``, ``tau phi1(tau A) B`` and (``with_phi2``) ``tau phi2(tau A) B`` from one
    exponential of an augmented matrix (Van Loan's block form; Al-Mohy and Higham, SIAM J.
    Sci. Comput. 33, 2011, thm. 2.1): ``expm([[tA, tB, 0], [0, 0, I], [0, 0, 0]])`` holds
    all three. ``tau phi1(tau A) B`` is the zero-order-hold input matrix."""
    n, k = impulse_matrix.shape
    size = n + (2 * k if with_phi2 else k)
    augmented = jnp.zeros((size, size), dtype=state_matrix.dtype)
    augmented = augmented.at[:n, :n].set(state_matrix * tau_s).at[:n, n : n + k].set(impulse_matrix * tau_s)
    if with_phi2:
        augmented = augmented.at[n : n + k, n + k :].set(jnp.eye(k))
    result = exponential(augmented)
    blocks = (result[:n, :n], result[:n, n : n + k])
    return blocks + ((result[:n, n + k :],) if with_phi2 else ())
