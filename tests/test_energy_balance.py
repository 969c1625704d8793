"""Energy balance of THIM drops: KE0 = pad work + c1/c2 dissipation + residual energy."""

import numpy as np
import pytest
from reference_drops import TIGHT_DROP_SOLVER, simulate

import helmetopt as ho


@pytest.mark.slow
@pytest.mark.parametrize("head", [ho.THIM.anterior_posterior(), ho.THIM.lateral()], ids=["ap", "lr"])
@pytest.mark.parametrize("speed_m_s", [5.5, 9.3])
def test_energy_is_conserved(head, speed_m_s):
    pad = ho.FluidDamper.constant_force(head.total_mass_kg, 0.035)
    # The speed as an array: both speeds (and both heads) share one compiled drop, the
    # tight reference drop of tests/test_exponential_dirk.py and tests/test_drop_fast.py
    # (rtol 1e-10: the balance checked below is 1e-6).
    t = simulate(ho.DropImpact(head, pad, solver=TIGHT_DROP_SOLVER), speed_m_s)
    initial = 0.5 * float(head.total_mass_kg) * speed_m_s**2
    # The pad work integrated alongside the state is the work the pad's force does on
    # the skull, the area under the sampled force-stroke curve: so the balance below is
    # physics, not the solver's bookkeeping agreeing with itself. Trapezoids over the
    # 2048 samples err at second order in the step (measured 4e-6 to 1.4e-5 here); a
    # wrong force, sign or missing phase would be off by O(1).
    area = np.trapezoid(np.asarray(t.force_N), np.asarray(t.stroke_m))
    assert float(t.pad_work_J) == pytest.approx(area, rel=1e-4)
    accounted = float(t.pad_work_J + t.brain_dissipated_J + t.residual_energy_J)
    assert accounted == pytest.approx(initial, rel=1e-6)
    # Every term is a real share of the budget: the brain dampers do dissipate.
    assert 0 < float(t.brain_dissipated_J) < 0.2 * initial
    assert float(t.pad_work_J) > 0.8 * initial


@pytest.mark.slow
def test_centre_of_mass_stops_when_pad_work_equals_kinetic_energy_for_rigid_head():
    head = ho.RigidHead(4.54)
    pad = ho.FluidDamper.constant_force(4.54, 0.04)
    # The compiled drop of tests/test_drop_closed_form.py.
    t = simulate(ho.DropImpact(head, pad), 7.4)
    assert float(t.brain_dissipated_J) == 0.0
    assert float(t.pad_work_J + t.residual_energy_J) == pytest.approx(float(t.initial_energy_J), rel=1e-6)
    assert float(t.residual_energy_J) < 1e-5 * float(t.initial_energy_J)
