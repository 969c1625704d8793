"""``helmetopt metrics``: injury metrics and concussion risk of a measured CSV record.

Sampling must be uniform (each step within 1% of the mean, which tolerates rounded
printed times); a non-uniform record is rejected, not resampled, because the CFC filter,
the differentiation of angular velocity and DAMAGE all assume one step, and silent
interpolation would move the peaks. With ``--cfc CLASS`` the linear acceleration is
filtered at that class and the angular velocity at CFC60 (SAE J211/1 practice for
angular velocity, as used for BrIC); without it no channel is filtered.

The record's vectors are in the SAE J211 head frame (x forward, y right, z down), as
laboratories report head kinematics; DAMAGE then matches the DAMAGE authors' reference
implementation (:func:`helmetopt.metrics.brain.damage`). With angular velocity, brain
strain (MPS95, CSDM15) comes from the KTH-trained network
(:mod:`helmetopt.metrics.strain`), fed the record as it is (its window and rate; the
network was trained on records of its own framing, docs/model.md section 11.1), with the
angular acceleration columns when the file has them, else the angular velocity
differentiated on the sample grid (central differences,
:func:`~helmetopt.metrics.kinematics.angular_acceleration`). A record whose features lie
outside the network's training spread is flagged, in the JSON and on stderr.
"""

import sys
from contextlib import nullcontext

from ..constants import J211_CLASSES
from . import _progress
from ._common import emit, refuse_invalid

ANGULAR_VELOCITY_CFC = 60
LONG_RECORD = 100_000
"""Samples from which the metrics' computation reports its duration on stderr."""


def register(commands) -> None:
    parser = commands.add_parser("metrics", help="injury metrics and concussion risk of a measured CSV record")
    parser.add_argument(
        "--csv",
        required=True,
        metavar="FILE",
        help="columns time_s,ax_g,ay_g,az_g [,wx_rad_s,wy_rad_s,wz_rad_s "
        "[,alphax_rad_s2,alphay_rad_s2,alphaz_rad_s2]], SAE J211 head axes (x forward, y right, z down); "
        "without the alpha columns (or with --cfc) the angular velocity is differentiated (central differences); "
        "with angular velocity, brain strain MPS95/CSDM15 from the KTH-trained network",
    )
    parser.add_argument(
        "--cfc",
        type=int,
        choices=J211_CLASSES,
        metavar="CLASS",
        help="SAE J211 class for linear acceleration (60, 180, 600, 1000)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def measure(signal, cfc_class: int | None) -> dict:
    """Every metric the record supports, keyed with units in the names."""
    from ..metrics.brain import brain_injury_criterion, damage
    from ..metrics.filters import cfc_filter
    from ..metrics.kinematics import angular_acceleration, hic15, hic36, peak_resultant, resultant
    from ..metrics.risk import RISK_FUNCTIONS
    from ..metrics.sampling import uniform_sample_interval_s
    from ..metrics.strain import KTHStrainNetwork

    time_s = signal.time_s
    sample_rate_hz = 1.0 / float(uniform_sample_interval_s(time_s))
    accel_g = signal.linear_accel_g
    if cfc_class is not None:
        accel_g = cfc_filter(accel_g, sample_rate_hz, cfc_class)
    resultant_g = resultant(accel_g)
    metrics = {
        "n_samples": int(time_s.size),
        "sample_rate_hz": sample_rate_hz,
        "cfc_class": cfc_class,
        "peak_linear_accel_g": peak_resultant(accel_g),
        "hic15": hic15(time_s, resultant_g),
        "hic36": hic36(time_s, resultant_g),
    }
    omega = signal.angular_velocity_rad_s
    if omega is not None:
        if cfc_class is not None:
            omega = cfc_filter(omega, sample_rate_hz, ANGULAR_VELOCITY_CFC)
        measured_alpha = signal.angular_accel_rad_s2 is not None and cfc_class is None
        alpha = signal.angular_accel_rad_s2 if measured_alpha else angular_acceleration(time_s, omega)
        strain = KTHStrainNetwork.shipped()(time_s, omega, alpha)
        metrics |= {
            "angular_velocity_cfc_class": None if cfc_class is None else ANGULAR_VELOCITY_CFC,
            "peak_angular_velocity_rad_s": peak_resultant(omega),
            "peak_angular_accel_rad_s2": peak_resultant(alpha),
            "bric": brain_injury_criterion(omega),
            "damage": damage(time_s, alpha),
            "angular_accel_source": "measured" if measured_alpha else "differentiated angular velocity",
            "mps95": strain.mps95,
            "csdm15": strain.csdm15,
            "strain_max_abs_feature_z": strain.max_abs_feature_z,
            "strain_out_of_distribution": bool(strain.out_of_distribution),
        }
    metrics["concussion_risk"] = {
        name: {
            "probability": risk.probability(metrics),
            "ci95": list(risk.ci95(metrics)) if risk.supports_ci95 else None,
        }
        for name, risk in RISK_FUNCTIONS.items()
        if all(metric in metrics for metric in risk.inputs)
    }
    return metrics


def run(args) -> int:
    from ..io.signals import read_signal_csv

    signal = read_signal_csv(args.csv, _progress.say)
    with (
        _progress.phase(f"metrics of {signal.time_s.size:,} samples")
        if signal.time_s.size > LONG_RECORD
        else nullcontext()
    ):
        metrics = measure(signal, args.cfc)
    refuse_invalid(metrics, [args.csv], f"the record {args.csv}")
    if metrics.get("strain_out_of_distribution"):
        from ..metrics.strain import extrapolation_warning

        print(extrapolation_warning(metrics["strain_max_abs_feature_z"], "this record"), file=sys.stderr)
    emit({"csv": args.csv, **metrics}, args.json, _render)
    return 0


def _render(p: dict) -> str:
    filtering = (
        "unfiltered" if p["cfc_class"] is None else f"linear CFC{p['cfc_class']}, angular CFC{ANGULAR_VELOCITY_CFC}"
    )
    lines = [
        f"metrics: {p['csv']} ({p['n_samples']} samples at {p['sample_rate_hz']:.6g} Hz, {filtering})",
        f"  peak linear accel     {p['peak_linear_accel_g']:.2f} g",
        f"  HIC15 / HIC36         {p['hic15']:.1f} / {p['hic36']:.1f}",
    ]
    if "bric" in p:
        lines += [
            f"  peak angular velocity {p['peak_angular_velocity_rad_s']:.2f} rad/s",
            f"  peak angular accel    {p['peak_angular_accel_rad_s2']:.0f} rad/s^2",
            f"  BrIC / DAMAGE         {p['bric']:.3f} / {p['damage']:.3f}",
            f"  MPS95 / CSDM15        {p['mps95']:.4f} / {p['csdm15']:.4f}"
            + (" (outside the network's training spread)" if p["strain_out_of_distribution"] else ""),
        ]
    for name, risk in p["concussion_risk"].items():
        band = "" if risk["ci95"] is None else f"  (95% CI {risk['ci95'][0]:.3g} to {risk['ci95'][1]:.3g})"
        lines.append(f"  risk {name:<28} {risk['probability']:.3g}{band}")
    return "\n".join(lines)
