"""What ``helmetopt drop``, ``helmetopt export-lsdyna --drop`` and ``helmetopt ocp``
share: a saved design's damper, the one compiled drop simulation, and a head's
parameters as the JSON outputs record them (private to the command line)."""

from . import _cache, _progress
from ._common import EXIT_SOLVER_FAILURE, fail, refuse_invalid

HISTORIES = ("time_s", "force_N", "head_accel_g", "stroke_m", "relative_displacement_m")
"""The drop's time histories that ``--plot`` draws (fields of ``DropTrajectory``)."""


def head_parameters(head) -> dict:
    """The parameters used, with units in their names, so a result can be reproduced."""
    from ..models.head import RigidHead

    if isinstance(head, RigidHead):
        return {"skull_mass_kg": head.mass_kg, "brain_mass_kg": 0.0}
    return {
        "skull_mass_kg": head.skull_mass_kg,
        "brain_mass_kg": head.brain_mass_kg,
        "k1_N_m": head.k1_N_m,
        "c1_N_s_m": head.c1_N_s_m,
        "c2_N_s_m": head.c2_N_s_m,
    }


def _drop_summary(sim, speed_m_s) -> dict:
    """The drop's summary fields and, under ``history``, its :data:`HISTORIES` (one
    function, so that repeat calls share a compile)."""
    from ..scenarios.drop import summarise

    trajectory = sim.simulate(speed_m_s)
    return {**_cache.fields(summarise(trajectory)), "history": {name: getattr(trajectory, name) for name in HISTORIES}}


def design_file_pad(design, location: str | None):
    """The fluid damper of a saved design (a read :class:`~helmetopt.io.design.DesignFile`)
    at ``location`` (its only location if None), and that location's name: the pad
    ``drop --design`` drops onto."""
    from ..scenarios.matrix import pad_for_test

    design_file = design.source
    names = design.location_names
    location = location if location is not None else (names[0] if len(names) == 1 else None)
    if location is None:
        fail(f"design {str(design_file)!r} has locations {', '.join(names)}; choose one with --location")
    rows = design.location_rows([location])
    return pad_for_test(design.design.pads(rows), 0), location


def simulate_drop(head, pad, speed_m_s: float, compiles: str):
    """``head`` dropped at ``speed_m_s`` [m/s] onto ``pad``: the summary fields and
    ``history`` of :func:`_drop_summary`, from the one compiled program every caller
    shares (``compiles`` names it for the progress line). A solver failure or a head
    that never stops exits 3."""
    import jax.numpy as jnp

    from ..scenarios.drop import DropImpact
    from ..scenarios.pad_drop import built_in_pad_choice

    with _progress.phase(f"drop: simulating {speed_m_s:g} m/s", compiles=compiles):
        simulate = _cache.cached_jit("drop", _drop_summary)
        # The speed as an array and the pad as its option of every built-in pad law: one
        # compiled program serves every speed and every built-in or fitted pad.
        summary = simulate(DropImpact(head, built_in_pad_choice(pad)), jnp.asarray(speed_m_s, dtype=float))
        succeeded, ended = bool(summary.solver_succeeded), bool(summary.impact_ended)
    if not succeeded:
        fail("the ODE solver failed (step limit reached); no result was produced", EXIT_SOLVER_FAILURE)
    if not ended:
        fail("the head did not stop within the 1 s horizon; no result was produced", EXIT_SOLVER_FAILURE)
    refuse_invalid(
        {name: value for name, value in vars(summary).items() if name != "history"},
        [f"{speed_m_s:g} m/s"],
        "the drop",
        max_stroke_m=pad.max_stroke_m,
        impact_energy_J=summary.initial_energy_J,
        may_be_nan=REBOUND_FIELDS,
    )
    return summary


REBOUND_FIELDS = ("rebound_speed_m_s", "restitution", "rebound_end_s")
"""Unknown (NaN) by contract when the rebound solve fails: reported as n/a, not refused."""


def pick_damper(liner, damper: str | None) -> str:
    """``damper`` of a liner design (checked: an unknown id names the valid ones), or its
    only damper when None; more than one and none given exits 2."""
    if damper is None:
        if len(liner.damper_ids) != 1:
            shown = ", ".join(liner.damper_ids)
            fail(
                f"liner design {liner.source!r} has {len(liner.damper_ids)} dampers; choose one with --damper ({shown})"
            )
        damper = liner.damper_ids[0]
    liner.damper_index(damper)
    return damper
