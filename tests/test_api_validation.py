"""Public constructors and metric functions refuse bad arguments with a ValueError that
names the argument, at construction or call (outside jit), instead of a raw NumPy error
or a plausible-looking number (found by experiments/fuzz_cli.py)."""

import numpy as np
import pytest

import helmetopt as ho
from helmetopt.metrics.brain import BRIC_CRITICAL_ANGULAR_VELOCITY_RAD_S, brain_injury_criterion, damage
from helmetopt.metrics.kinematics import resultant
from helmetopt.optimize.batches import DropBatch

T = np.arange(200) * 1e-4


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: ho.RigidHead([4.5, 5.0]), r"head mass \[kg\] must be one number, got shape \[2\]"),
        (lambda: DropBatch(ho.RigidHead(4.54), [-5.0]), r"DropBatch speeds_m_s \[m/s\] must be > 0"),
        (lambda: DropBatch(ho.RigidHead(4.54), [float("nan")]), r"DropBatch speeds_m_s \[m/s\] must be finite"),
        (lambda: DropBatch(ho.RigidHead(4.54), []), r"one or more speeds \[m/s\] in a list, got shape \[0\]"),
        # A 1-D signal is not a vector per sample: its "resultant" would be the norm of the whole record.
        (lambda: resultant(np.ones(200)), r"resultant needs x, y, z on the last axis .* got shape \[200\]"),
        (lambda: resultant(np.ones((4, 2))), r"got shape \[4, 2\]"),
        (lambda: brain_injury_criterion(np.ones((5, 3)), (-1.0, 1.0, 1.0)), "critical_rad_s .* must be > 0"),
        (lambda: brain_injury_criterion(np.ones((5, 3)), (1.0, 1.0)), "must give 3 critical angular velocities"),
        (lambda: damage(T, np.zeros((T.size - 1, 3))), r"DAMAGE needs time_s \[t\] and .* \[200\] and \[199, 3\]"),
        (lambda: damage(T, np.zeros(T.size)), r"got shapes \[200\] and \[200\]"),
        (lambda: ho.KnotOrifice.from_areas([], []), "one area per knot fraction, at least 2"),
        (lambda: ho.KnotOrifice.from_areas([0.0, 0.5, 1.0], [2e-5, 1e-5]), r"got \[2\] areas for \[3\] fractions"),
    ],
)
def test_bad_arguments_are_one_line_value_errors(call, message, unchecked_types):
    with pytest.raises(ValueError, match=message) as error:
        call()
    assert "\n" not in str(error.value)


def test_the_checked_functions_still_take_their_valid_shapes():
    # BrIC takes the resultant of a [3] vector of peaks (DAMAGE's [t, 3] records: test_brain).
    assert float(resultant(np.array([3.0, 4.0, 0.0]))) == 5.0
    omega = np.zeros((5, 3))
    omega[2] = [BRIC_CRITICAL_ANGULAR_VELOCITY_RAD_S[0], 0.0, 0.0]  # the x axis's critical value: BrIC 1
    assert float(brain_injury_criterion(omega)) == pytest.approx(1.0, rel=1e-12)
    assert DropBatch(ho.RigidHead(4.54), [5.0, 6.0]).speed_m_s.shape == (2,)
