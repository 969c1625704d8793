"""Checks a simulated result must pass before any command reports it.

A number the solver produced is not yet a result: a step limit reached, a tolerance so
loose that the controller never resolves the contact, or a NaN that slipped through a
metric all give numbers (HIC15 of 1e23, a 0.2 m stroke on a 40 mm damper). Every command
that reports simulated metrics (``drop``, ``evaluate``, ``compare``, ``sweep``,
``optimize``, ``export-lsdyna --drop``) passes them through :func:`result_problems`
first, and refuses (exit 3) a result with any problem; the one rule for what a problem
is lives here.

The rules, each a physical or numerical truth (not a tuned threshold):

- the solver reported success for every test (``solver_succeeded``);
- every metric is finite (a few, named by the caller, may be NaN by contract: a rebound
  that a failed rebound solve leaves unknown);
- the stroke used is at most the pad's stroke plus how far the end stop can be pressed
  in by all of the impact's energy (:func:`end_stop_reach_m`): past that, energy was
  created, so the solution is wrong whatever the solver said;
- where the energies are integrated (the adaptive drop), they balance to
  :data:`ENERGY_BALANCE_TOLERANCE` of the impact's energy;
- where the solver iterates its stages to convergence (the fixed-step exponential DIRK,
  ``newton_residual``), the unconverged remainder is at most
  :data:`NEWTON_RESIDUAL_LIMIT`: past it, the result is that of a solve that stopped
  short, however finite it looks.
"""

from collections.abc import Mapping, Sequence

import numpy as np
from jaxtyping import ArrayLike

from ..models.pads.base import BottomingContact

ENERGY_BALANCE_TOLERANCE = 0.01
"""Largest ``|initial - (pad + brain + residual)| / initial`` energy [-] of a reported
drop: the default tolerances hold it to ~1e-6 (docs/model.md section 9), so 1 % is
three orders of magnitude of margin, and far below an error that changes a metric."""


NEWTON_RESIDUAL_LIMIT = 1e-2
"""Largest Newton residual [-] of a reported run (``newton_residual`` of
:class:`~helmetopt.solvers.ImpactSolution`): the impulse of the end stages' unconverged
force remainder over the contacts' impulse, which bounds to first order the relative
error that iterations stopped short put into the velocity change the contacts impose.
The default step's own error is 1e-3 of the peak metrics, so the limit lets the
iterations add at most ten times that; a solve in Newton's convergent regime stays far
below it (docs/model.md section 9, Newton convergence)."""


def end_stop_reach_m(energy_J: ArrayLike, contact: BottomingContact | None = None) -> np.ndarray:
    """The deepest the end stop ``contact`` (``None``: the default one) can be pressed in
    [m] by ``energy_J`` [J].

    Its force ``k p^2 / (p + w)`` is at least ``k (p - w)``, so pressing it in by ``p``
    takes at least ``k (p^2 / 2 - w p)`` of work; with all of the impact's energy at most
    spent there, ``p <= w + sqrt(w^2 + 2 E / k)``. (The pad's own force only lowers it.)
    """
    contact = BottomingContact() if contact is None else contact
    k, w = float(contact.stiffness_N_m), float(contact.onset_width_m)
    energy = np.maximum(np.asarray(energy_J, dtype=float), 0.0)
    return np.asarray(w + np.sqrt(w**2 + 2.0 * energy / k))


def result_problems(
    metrics: Mapping[str, ArrayLike],
    labels: Sequence[str],
    max_stroke_m: ArrayLike | None = None,
    impact_energy_J: ArrayLike | None = None,
    contact: BottomingContact | None = None,
    may_be_nan: Sequence[str] = (),
) -> list[str]:
    """What makes ``metrics`` (name -> one value per test, in the order of ``labels``)
    no result, one line per test and rule (empty: every rule holds; module docstring).

    ``max_stroke_m`` and ``impact_energy_J`` [m, J] (per test, or one for all) enable
    the stroke rule, which reads ``stroke_used_m``; the energy balance is checked where
    ``metrics`` has ``initial_energy_J``, ``pad_work_J``, ``brain_dissipated_J`` and
    ``residual_energy_J``, the Newton convergence where it has ``newton_residual``.
    ``may_be_nan`` names metrics that may be NaN by contract; ``contact`` is the end stop
    (``None``: the default :class:`~helmetopt.models.BottomingContact`)."""
    labels = list(labels)
    n = len(labels)

    def per_test(value) -> np.ndarray:
        return np.broadcast_to(np.asarray(value), (n,))

    problems = []
    if "solver_succeeded" in metrics:
        failed = ~per_test(metrics["solver_succeeded"]).astype(bool)
        problems += [f"{labels[i]}: the ODE solver failed (step limit reached)" for i in np.flatnonzero(failed)]
    for name, value in metrics.items():
        array = np.asarray(value)
        if name in may_be_nan or array.dtype == bool or not np.issubdtype(array.dtype, np.number):
            continue
        bad = ~np.isfinite(array.reshape(n, -1)).all(axis=1) if array.size else np.zeros(n, bool)
        problems += [f"{labels[i]}: {name} is not finite" for i in np.flatnonzero(bad)]
    if max_stroke_m is not None and impact_energy_J is not None and "stroke_used_m" in metrics:
        stroke, used = per_test(max_stroke_m).astype(float), per_test(metrics["stroke_used_m"]).astype(float)
        limit = stroke + end_stop_reach_m(per_test(impact_energy_J), contact)
        for i in np.flatnonzero(used > limit):
            problems.append(
                f"{labels[i]}: stroke used {used[i]:.4g} m is past the pad's {stroke[i]:.4g} m plus the "
                f"{limit[i] - stroke[i]:.2g} m that all the impact's energy could press its end stop in"
            )
    energies = ("initial_energy_J", "pad_work_J", "brain_dissipated_J", "residual_energy_J")
    if all(name in metrics for name in energies):
        initial, pad, brain, residual = (per_test(metrics[name]).astype(float) for name in energies)
        error = np.abs(initial - (pad + brain + residual)) / np.maximum(initial, np.finfo(float).tiny)
        for i in np.flatnonzero(error > ENERGY_BALANCE_TOLERANCE):
            problems.append(
                f"{labels[i]}: the energies do not balance (initial {initial[i]:.4g} J, pad {pad[i]:.4g} J, "
                f"brain {brain[i]:.4g} J, residual {residual[i]:.4g} J)"
            )
    if "newton_residual" in metrics:
        residual = per_test(metrics["newton_residual"]).astype(float)
        for i in np.flatnonzero(residual > NEWTON_RESIDUAL_LIMIT):
            problems.append(
                f"{labels[i]}: the solver's Newton iterations did not converge (unconverged impulse "
                f"{residual[i]:.2g} of the contact impulse, limit {NEWTON_RESIDUAL_LIMIT:g}; raise the solver's "
                "newton_iterations or shorten its step_s)"
            )
    return problems


def problems_text(problems: Sequence[str], what: str) -> str:
    """One line for a result refused for ``problems`` (non-empty): the first, and how
    many more; ``what`` names the result."""
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return (
        f"{what} gives no valid result: {problems[0]}{more}; nothing was written or reported. Check the "
        "solver tolerances and the inputs' units"
    )
