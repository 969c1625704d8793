"""Pad fitting from drop-test CSV: synthetic records from known parameters plus noise,
written to CSV, read back, filtered and integrated as in the paper, then fitted."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from png_file import is_png
from readme_examples import run_commands

import helmetopt  # noqa: F401
from helmetopt._validate import InputError
from helmetopt.cli._drops import simulate_drop
from helmetopt.io.drop_csv import read_drop_csv, reconstruct_drop
from helmetopt.models.head import RigidHead
from helmetopt.models.pads import FoamPad
from helmetopt.optimize.fit_uncertainty import fit_uncertainty
from helmetopt.optimize.pad_fit import fit_pad, force_error
from helmetopt.scenarios.drop import STANDARD_GRAVITY_M_S2

TRUE = {"plateau_stress_Pa": 4.0e5, "yield_fraction": 0.05, "densification_ratio": 4.0, "return_fraction": 0.2}
START = {"plateau_stress_Pa": 5.5e5, "yield_fraction": 0.08, "densification_ratio": 2.5, "return_fraction": 0.35}
SPEEDS = (3.2, 4.2, 5.5)
NOISE = 0.01  # Gaussian noise, 1% of each signal's peak
LOGGED_EVERY = 5
"""The records keep every 5th of the drop's 2048 samples: about 10 kHz, the paper's rate."""


def foam(values):
    rest = {k: v for k, v in values.items() if k != "plateau_stress_Pa"}
    return FoamPad(3.6e-3, values["plateau_stress_Pa"], 0.035, **rest)


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    rng = np.random.default_rng(0)
    out = []
    for speed in SPEEDS:
        # helmetopt drop's drop of the 5 kg mass onto the foam (its compiled drop of every
        # built-in pad law, which this file's SHARED_COMPILES unit shares).
        history = simulate_drop(RigidHead(5.0), foam(TRUE), speed, "drop-rigid-foam").history
        time = np.asarray(history["time_s"])[::LOGGED_EVERY]
        accel = np.asarray(history["head_accel_g"])[::LOGGED_EVERY] * STANDARD_GRAVITY_M_S2
        force = np.asarray(history["force_N"])[::LOGGED_EVERY]
        accel = accel + NOISE * accel.max() * rng.standard_normal(accel.shape)
        force = force + NOISE * force.max() * rng.standard_normal(force.shape)
        path = tmp_path_factory.mktemp("drop") / f"drop_{speed}.csv"
        np.savetxt(
            path, np.column_stack([time, accel, force]), delimiter=",", header="time_s,accel_m_s2,force_N", comments=""
        )
        out.append(reconstruct_drop(*read_drop_csv(path), impact_speed_m_s=speed))
        CSV_PATHS.append(path)
        SIMULATED_MAX_STROKE_M.append(float(np.max(history["stroke_m"])))
    return out


CSV_PATHS = []
"""The records' CSV files, as the fixture wrote them (for the command-line test)."""
SIMULATED_MAX_STROKE_M = []
"""The simulated (noise-free) maximum stroke [m] of each record's drop."""


@pytest.fixture(scope="module")
def fit(records):
    samples = [record.force_samples() for record in records]
    return fit_pad(foam(START), samples, list(TRUE), adam_steps=100, lbfgs_steps=60)


@pytest.mark.slow
def test_reconstructed_stroke_matches_the_simulated_one(records):
    # Double integration of the filtered, noisy deceleration against the simulation the
    # record came from: its maximum stroke within 2% (noise integrates to a random walk,
    # the zero-phase filter adds no lag).
    record = records[-1]
    assert float(jnp.max(record.stroke_m)) == pytest.approx(SIMULATED_MAX_STROKE_M[-1], rel=0.02)
    assert float(record.stroke_rate_m_s[0]) == pytest.approx(5.5, rel=1e-12)


@pytest.mark.slow
def test_fit_recovers_known_parameters_from_noisy_drops(fit, records):
    recovered = {name: float(value) for name, value in fit.values.items()}
    # Plateau and onset shape every sample; the unloading branch is short and noisy;
    # densification shows only in the last millimetres of the 5.5 m/s drop.
    tolerance = {"plateau_stress_Pa": 0.03, "yield_fraction": 0.1, "return_fraction": 0.1, "densification_ratio": 0.2}
    for name, true in TRUE.items():
        assert recovered[name] == pytest.approx(true, rel=tolerance[name]), name
    # The starting guess was off by 30-60%: the fit moved every parameter towards the truth.
    for name, true in TRUE.items():
        assert abs(recovered[name] - true) < 0.5 * abs(START[name] - true), name
    # A least-squares optimum does no worse than any point, the true parameters included
    # (whose loss on these records is the noise's and the reconstructed stroke's error).
    truth = force_error(foam(TRUE), [record.force_samples() for record in records])
    assert float(fit.loss) <= float(truth)


@pytest.mark.slow
def test_unknown_parameter_name_is_rejected(records):
    with pytest.raises(InputError, match="has no parameter 'stiffness'"):
        fit_pad(foam(START), [records[0].force_samples()], ["stiffness"])


@pytest.mark.slow
def test_a_drop_record_is_not_taken_for_its_arrays(records, unchecked_types):
    with pytest.raises(InputError, match="takes ForceSamples, got DropRecord"):
        fit_pad(foam(START), records, ["plateau_stress_Pa"])


def test_csv_without_the_force_column_is_rejected(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("time_s,accel_m_s2\n0,1\n")
    with pytest.raises(InputError, match="missing column\\(s\\) force_N"):
        read_drop_csv(path)


@pytest.mark.slow
def test_standard_errors_cover_the_truth_and_rank_the_parameters(fit, records):
    uncertainty = fit_uncertainty(fit, [record.force_samples() for record in records])
    error = dict(zip(uncertainty.names, uncertainty.standard_error))
    # Noise in the force is what the errors describe: the three parameters the whole
    # record shapes lie within 4 of them. Densification shows only in the last
    # millimetres, where the doubly integrated stroke has drifted (a bias the errors do
    # not hold; the module docstring says so), so it is not checked here.
    for name in ("plateau_stress_Pa", "yield_fraction", "return_fraction"):
        assert abs(float(fit.values[name]) - TRUE[name]) < 4 * error[name], name
    relative = dict(zip(uncertainty.names, uncertainty.relative_error))
    # The plateau shapes every sample; densification shows only in the last millimetres.
    assert relative["plateau_stress_Pa"] < relative["densification_ratio"]
    corr = uncertainty.correlation
    assert np.allclose(np.diag(corr), 1.0) and np.allclose(corr, corr.T) and np.all(np.abs(corr) <= 1 + 1e-9)


@pytest.mark.slow
def test_fit_pad_cli_writes_the_fit_its_errors_and_a_plot(records, tmp_path, capsys, monkeypatch):
    """With no steps the fit stays at the built-in foam, with its standard errors; the
    README's fit-pad, on the same drops as a lab logs them (headers t, a, F, time in
    ms: its ``--columns`` and ``--time-unit``), reads the same records, so it reports
    the same errors (readme_examples.SIZES: no steps; the fit tests above run them)."""
    import json

    from helmetopt.cli import main
    from helmetopt.scenarios.helmets import single_pad

    args = ["fit-pad", *map(str, CSV_PATHS), "--pad", "foam", "--stroke", "0.035", "--area", "3.6e-3"]
    args += ["--speed", *map(str, SPEEDS), "--adam-steps", "0", "--lbfgs-steps", "0", "--out", str(tmp_path), "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    start = single_pad("foam", 3.6e-3, 0.035)
    for name, entry in out["fitted"].items():  # no steps: the fit stays at the built-in foam
        assert entry["value"] == pytest.approx(float(getattr(start, name)), rel=1e-12)
        assert 0 < entry["standard_error"] < entry["value"]
    assert json.loads((tmp_path / "fit.json").read_text())["fitted"] == out["fitted"]
    assert is_png(tmp_path / "fit.png")

    monkeypatch.chdir(tmp_path)
    for path in CSV_PATHS:
        time_s, accel, force = np.loadtxt(path, delimiter=",", skiprows=1, unpack=True)
        rows = np.column_stack([1e3 * time_s, accel, force])
        np.savetxt(tmp_path / path.name, rows, delimiter=",", header="t,a,F", comments="")
    (printed,) = run_commands("helmetopt fit-pad", capsys)
    fitted = json.loads((tmp_path / "fit" / "fit.json").read_text())["fitted"]
    assert is_png(tmp_path / "fit" / "fit.png")
    for name, entry in out["fitted"].items():
        assert fitted[name]["value"] == entry["value"], name
        assert fitted[name]["standard_error"] == pytest.approx(entry["standard_error"], rel=1e-9), name
        assert name in printed


def test_csv_columns_are_mapped_and_a_bad_row_is_named(tmp_path):
    path = tmp_path / "renamed.csv"
    path.write_text("t,a,F\n" + "".join(f"{i},{i},{i}\n" for i in range(9)) + "9,x,9\n")
    with pytest.raises(InputError, match="line 11, column a: 'x' is not a finite number"):
        read_drop_csv(path, {"time_s": "t", "accel_m_s2": "a", "force_N": "F"})
    path.write_text("t,a,F\n" + "".join(f"{i},{2 * i},{3 * i}\n" for i in range(9)))
    time, accel, force = read_drop_csv(path, {"time_s": "t", "accel_m_s2": "a", "force_N": "F"})
    assert time.tolist() == list(range(9)) and accel[-1] == 16 and force[-1] == 24


@pytest.mark.parametrize(
    "row, message",
    [
        (
            "0.0005,1e300,3",
            r"line 7, column accel_m_s2: 1e300 is outside \[-1e\+09, 1e\+09\] m/s\^2 .*; check the units",
        ),
        ("0.0005,nan,3", "line 7, column accel_m_s2: 'nan' is not a finite number"),
        ("0.0005,x,3", "line 7, column accel_m_s2: 'x' is not a finite number"),
        ("0.0005,1", "line 7, column force_N: '' is not a finite number"),
        ("0.0005,1,3,4", "line 7 has 4 fields, the header 3"),
    ],
)
def test_bad_drop_rows_name_the_line(tmp_path, row, message):
    rows = [f"{i * 1e-4},{i},{i}" for i in range(5)] + [row] + [f"{i * 1e-4},{i},{i}" for i in range(6, 12)]
    path = tmp_path / "drop.csv"
    path.write_bytes(("\ufefftime_s,accel_m_s2,force_N\n" + "\n".join(rows) + "\n").encode())
    with pytest.raises(InputError, match=message):
        read_drop_csv(path)


def test_a_byte_order_mark_is_skipped_in_drop_records(tmp_path):
    path = tmp_path / "drop.csv"
    rows = [f"{i * 1e-4},{i},{2 * i}" for i in range(10)]
    path.write_bytes(("\ufefftime_s,accel_m_s2,force_N\n" + "\n".join(rows) + "\n").encode())
    time_s, accel, force = read_drop_csv(path)
    np.testing.assert_array_equal(force, 2 * np.arange(10))


def _half_sine_drop(folder, unit="m/s2", mass_kg=5.0, speed=5.5, stroke_m=0.03, share=0.7, name="pulse.csv"):
    """A drop record with no simulation: a rigid ``mass_kg`` stopped by a half-sine
    deceleration that stops it from ``speed`` within ``stroke_m`` (period ``T = 2 D / v``,
    peak ``pi v / 2T``), logged for the first ``share`` of the pulse (the head still
    compressing the pad: no unloading), with ``F = m a``; the deceleration in ``unit``."""
    duration = 2 * stroke_m / speed
    time = np.linspace(0.0, share * duration, 400)
    accel = np.pi * speed / (2 * duration) * np.sin(np.pi * time / duration)
    column = accel / STANDARD_GRAVITY_M_S2 if unit == "g" else accel
    path = folder / name
    rows = np.column_stack([time, column, mass_kg * accel])
    np.savetxt(path, rows, delimiter=",", header="time_s,accel_m_s2,force_N", comments="")
    return path


@pytest.mark.parametrize(
    "unit, flag, mass, fix",
    [("g", "m/s2", 49.0, "give --accel-unit g"), ("m/s2", "g", 0.51, "give --accel-unit m/s2")],
)
def test_a_deceleration_in_the_wrong_unit_is_named_not_fitted(tmp_path, capsys, unit, flag, mass, fix):
    """The issue's case (a g column read as m/s^2 ended in a traceback or a fit of 5e-32)
    and its reverse: a 5 kg drop then implies a 49 kg (or 0.51 kg) head and a stroke far
    past (or far short of) the pad's, which one exit-2 line names with the unit that fits."""
    from helmetopt.cli import main

    path = _half_sine_drop(tmp_path, unit)
    with pytest.raises(SystemExit) as exit_:
        main(["fit-pad", str(path), "--pad", "foam", "--speed", "5.5", "--stroke", "0.035", "--accel-unit", flag])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and "Traceback" not in err
    implied = float(err.split("F/a = ")[1].split(" kg")[0])
    assert implied == pytest.approx(mass, rel=0.02)  # 5 kg times or over g = 9.80665
    assert fix in err and "implies a dropped mass" in err and "stroke of" in err


def test_fit_flags_name_a_runaway_value_and_a_zero_error():
    from helmetopt.cli.fit_pad import fit_flags

    assert fit_flags(4.1, 4.0, 0.2) == []
    assert "0 to round-off" in fit_flags(0.2, 0.2, 4.6e-16)[0]
    (runaway, zero) = fit_flags(5e-32, 4.0, 0.0)  # the densification ratio
    assert "lower bound (0)" in runaway and "standard error is 0" in zero
    assert "upper bound" in fit_flags(4e4, 4.0, 1.0)[0]
    assert fit_flags(4.0, 4.0, float("nan")) == ["standard error is nan: these drops do not determine it"]


@pytest.mark.slow
def test_a_parameter_the_drops_do_not_show_is_flagged_and_the_fit_is_a_helmet(tmp_path, capsys):
    """A record that never unloads holds no information on the return fraction: its
    standard error is 0, which fit-pad flags on stderr and in the JSON (the text no
    longer breaks on an undefined error). The fit.json it writes is then a pad: read
    back, it is the built-in foam with the fitted values, over any area and stroke."""
    import json

    from helmetopt.cli import main
    from helmetopt.io.pad_fit_file import read_pad_fit
    from helmetopt.scenarios.helmets import single_pad

    path = _half_sine_drop(tmp_path)
    args = ["fit-pad", str(path), "--pad", "foam", "--speed", "5.5", "--stroke", "0.035", "--out", str(tmp_path)]
    args += ["--parameters", "plateau_stress_Pa,return_fraction", "--adam-steps", "0", "--lbfgs-steps", "0"]
    assert main([*args, "--json"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    # Zero but for the pseudo-inverse's round-off.
    assert out["fitted"]["return_fraction"]["standard_error"] < 1e-12 and out["suspect"] is True
    assert out["fitted"]["plateau_stress_Pa"]["flags"] == []
    assert "warning: return_fraction standard error is 0 to round-off" in captured.err
    fitted = read_pad_fit(tmp_path / "fit.json")
    assert fitted.technology == "foam" and fitted.values == {k: v["value"] for k, v in out["fitted"].items()}
    pad = fitted.pad(1e-3, 0.03)
    built_in = single_pad("foam", 1e-3, 0.03)
    for name in ("plateau_stress_Pa", "return_fraction"):
        assert float(getattr(pad, name)) == out["fitted"][name]["value"]
    assert float(pad.area_m2) == 1e-3 and float(pad.max_stroke_m) == 0.03
    assert float(pad.yield_fraction) == float(built_in.yield_fraction)  # not fitted: the built-in value


def _fit_file(folder, values: dict, name="fit.json", area_m2=3.6e-3, stroke_m=0.035):
    """A fit.json as fit-pad writes it (the keys a fitted pad is read from)."""
    import json

    fitted = {key: {"value": value, "start": value, "standard_error": 0.01 * value} for key, value in values.items()}
    record = {"format": "helmetopt-pad-fit/1", "pad": "foam", "fitted": fitted, "area_m2": area_m2}
    path = folder / name
    path.write_text(json.dumps(record | {"max_stroke_m": stroke_m}))
    return path


def test_a_broken_fit_file_is_a_one_line_error(tmp_path):
    from helmetopt.io.pad_fit_file import read_pad_fit

    good = {"plateau_stress_Pa": 4e5}
    with pytest.raises(InputError, match="'stiffness' is not a parameter of the foam pad"):
        read_pad_fit(_fit_file(tmp_path, {"stiffness": 1.0}))
    with pytest.raises(InputError, match="max_stroke_m 35 m is not a plausible helmet pad stroke"):
        read_pad_fit(_fit_file(tmp_path, good, stroke_m=35))
    with pytest.raises(InputError, match="fitted plateau_stress_Pa value must be a finite number > 0"):
        read_pad_fit(_fit_file(tmp_path, {"plateau_stress_Pa": -1.0}))


@pytest.mark.slow
def test_drop_onto_a_fit_file_drops_onto_its_fitted_pad(tmp_path, capsys):
    """``drop --pad fit.json``: a fit that holds the built-in foam's values drops exactly as
    ``--pad foam`` on the tested piece; one with another plateau stress is that pad (its
    parameters in the JSON), and the head that stops on it does the pad's work."""
    import json

    from helmetopt.cli import main
    from helmetopt.scenarios.helmets import single_pad

    built_in = single_pad("foam", 3.6e-3, 0.035)
    same = _fit_file(tmp_path, {name: float(getattr(built_in, name)) for name in TRUE}, "same.json")
    stiffer = _fit_file(tmp_path, {"plateau_stress_Pa": 6e5}, "stiffer.json")
    runs = {}
    for label, pad in (("foam", "foam"), ("same", str(same)), ("stiffer", str(stiffer))):
        stroke = ["--stroke", "0.035", "--area", "3.6e-3"] if pad == "foam" else []
        assert main(["drop", "--pad", pad, "--speed", "4.0", "--mass", "5.0", *stroke, "--json"]) == 0
        runs[label] = json.loads(capsys.readouterr().out)
    assert runs["same"]["peak_force_N"] == pytest.approx(runs["foam"]["peak_force_N"], rel=1e-12)
    assert runs["same"]["stroke_used_m"] == pytest.approx(runs["foam"]["stroke_used_m"], rel=1e-12)
    assert runs["stiffer"]["pad"]["plateau_stress_Pa"] == 6e5 and runs["stiffer"]["max_stroke_m"] == 0.035
    assert runs["stiffer"]["pad"]["model"] == f"FoamPad fitted in {stiffer}"
    # A stiffer plateau stops the same head in less stroke, with the same energy.
    assert runs["stiffer"]["stroke_used_m"] < runs["foam"]["stroke_used_m"]
    energy = runs["stiffer"]["energy_J"]
    assert energy["pad"] + energy["residual"] == pytest.approx(energy["initial"], rel=1e-6)


@pytest.mark.slow
def test_a_fit_file_is_a_helmet_for_compare_and_evaluate(tmp_path, capsys):
    """``compare fit.json foam`` and ``evaluate --helmet fit.json`` on a one-test matrix:
    a fit holding the built-in foam's stress law is the foam helmet (equal numbers,
    direction 'equal'); evaluate gives compare's numbers for it, and a fit of other
    values other numbers. The fit is its technology's option of the built-in helmets'
    pad choice, so one compiled program scores both: the same PyTree, shapes and dtypes,
    the fitted values in that option only."""
    import json

    import jax
    from user_matrix import user_matrix

    from helmetopt.cli import main
    from helmetopt.constants import HELMETS
    from helmetopt.scenarios.helmets import fitted_helmet_choice_pads, helmet_choice_pads, single_pad
    from helmetopt.scenarios.matrix import load_test_matrix

    built_in = single_pad("foam", 3.6e-3, 0.035)
    fit = _fit_file(tmp_path, {name: float(getattr(built_in, name)) for name in TRUE})
    matrix = user_matrix(tmp_path, locations=("C",))
    nfl = load_test_matrix()
    choice = helmet_choice_pads(HELMETS, HELMETS.index("foam"), nfl)
    fitted_choice = fitted_helmet_choice_pads(HELMETS, "foam", {"plateau_stress_Pa": 5.0e5}, nfl)
    assert jax.tree.structure(fitted_choice) == jax.tree.structure(choice)
    assert list(map(jax.typeof, jax.tree.leaves(fitted_choice))) == list(map(jax.typeof, jax.tree.leaves(choice)))
    foam_option = HELMETS.index("foam")
    np.testing.assert_array_equal(fitted_choice.options[foam_option].plateau_stress_Pa, np.full(nfl.num_tests, 5.0e5))
    np.testing.assert_array_equal(fitted_choice.index, choice.index)
    unchanged = eqx.tree_at(lambda c: c.options[foam_option].plateau_stress_Pa, fitted_choice, replace_fn=lambda _: 0)
    expected = eqx.tree_at(lambda c: c.options[foam_option].plateau_stress_Pa, choice, replace_fn=lambda _: 0)
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(unchanged), jax.tree.leaves(expected)))
    assert main(["compare", str(fit), "foam", "--matrix", str(matrix), "--json"]) == 0
    compared = json.loads(capsys.readouterr().out)
    fitted, foam = compared["summary"][str(fit)], compared["summary"]["foam"]
    assert fitted["combined_metric"] == pytest.approx(foam["combined_metric"], rel=1e-9)
    assert fitted["mean_hic15"] == pytest.approx(foam["mean_hic15"], rel=1e-9)
    assert abs(compared["difference_percent"]["foam"]["mean_damage"]) < 1e-7
    assert main(["evaluate", "--helmet", str(fit), "--matrix", str(matrix), "--json"]) == 0
    evaluated = json.loads(capsys.readouterr().out)
    assert evaluated["combined_metric"] == fitted["combined_metric"] and evaluated["helmet_mass_kg"] is None
    stiffer = _fit_file(tmp_path, {"plateau_stress_Pa": 1.5 * float(built_in.plateau_stress_Pa)}, name="stiffer.json")
    assert main(["evaluate", "--helmet", str(stiffer), "--matrix", str(matrix), "--json"]) == 0
    other = json.loads(capsys.readouterr().out)["tests"][0]["peak_linear_accel_g"]
    assert abs(other / evaluated["tests"][0]["peak_linear_accel_g"] - 1) > 0.01  # the fit's values, not foam's
