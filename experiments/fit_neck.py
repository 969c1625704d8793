"""Identify the Hybrid III neck's bending laws from the 49 CFR 572.33 pendulum corridors.

For each mode (flexion, extension) the branch's four parameters (stiffness, cubic
stiffness, damping, return fraction) are fitted so that the simulated test's six
corridor quantities (peak rotation and its time, its return through zero, peak OC
moment, its time, its return through zero) sit inside their corridors, as close to the
middle as the model allows: a least-squares fit (scipy, finite differences) of
``z = (value - middle) / half-width`` with a steep penalty beyond ``|z| = 0.6``.

The fit is repeated for each value of the ASSUMED OC offset below the CG on its prior
range, so that experiments/strain_gap.py can sample that offset with a neck that still
passes the certification. Writes experiments/out/neck_fit.json; the row of the data
file's ``oc_below_cg_m`` goes into helmetopt/data/hybrid3_neck.toml by hand.
Run: python experiments/fit_neck.py   (about five minutes on two cores)
"""

import json
import sys
from pathlib import Path

import equinox as eqx
import numpy as np
from scipy.optimize import least_squares

import helmetopt  # noqa: F401  (float64)
from helmetopt.models.neck import HybridIIIHeadNeck, NeckBendingLaw, SagittalNeck
from helmetopt.scenarios.neck_pendulum import CORRIDOR_KEYS, MODES, certification_report, load_pendulum_test

OUT = Path(__file__).parent / "out"
OFFSETS_M = (0.05, 0.0575, 0.065, 0.0725, 0.08)
KEYS = CORRIDOR_KEYS
STARTS = (
    (15.0, 45.0, 0.2, 0.45),
    (25.0, 43.0, 0.27, 0.5),
    (30.0, 40.0, 0.3, 0.55),
    (40.0, 10.0, 0.3, 0.3),
    (40.0, 10.0, 1.5, 0.7),
)
"""Starting points (k, q, c, r); each fit also starts from the branch it replaces."""


def law_from(x) -> NeckBendingLaw:
    k, q, c = np.exp(x[:3])
    return NeckBendingLaw(k, q, c, 1.0 / (1.0 + np.exp(-x[3])))


def with_branch(head_neck: HybridIIIHeadNeck, mode: str, law: NeckBendingLaw) -> HybridIIIHeadNeck:
    sagittal = head_neck.sagittal
    sagittal = SagittalNeck(law, sagittal.extension) if mode == "flexion" else SagittalNeck(sagittal.flexion, law)
    return eqx.tree_at(lambda h: h.sagittal, head_neck, sagittal)


def measured(report: dict) -> np.ndarray:
    return np.array([report["measured"][k] for k in KEYS])


def fit_branch(head_neck: HybridIIIHeadNeck, mode: str) -> tuple[NeckBendingLaw, dict]:
    test = load_pendulum_test(mode)
    low = np.array([test.corridor[k][0] for k in KEYS])
    high = np.array([test.corridor[k][1] for k in KEYS])
    middle, half = (low + high) / 2, (high - low) / 2

    def residual(x):
        z = (measured(certification_report(with_branch(head_neck, mode, law_from(x)), test)) - middle) / half
        return np.concatenate([5.0 * np.maximum(np.abs(z) - 0.6, 0.0), 0.1 * z])

    current = head_neck.sagittal.flexion if mode == "flexion" else head_neck.sagittal.extension
    here = tuple(
        float(v) for v in (current.stiffness_N_m_rad, current.cubic_stiffness_N_m_rad3, current.damping_N_m_s_rad)
    ) + (float(current.return_fraction),)
    best = None
    for k, q, c, r in (here, *STARTS):
        k = max(k, 1e-3)
        start = np.array([np.log(k), np.log(q), np.log(c), np.log(r / (1 - r))])
        result = least_squares(residual, start, diff_step=0.05, max_nfev=40)
        if best is None or result.cost < best.cost:
            best = result
    law = law_from(best.x)
    report = certification_report(with_branch(head_neck, mode, law), test)
    report.pop("response")
    return law, report


def main() -> None:
    base = HybridIIIHeadNeck.from_toml()  # each offset's fit starts from the last one's
    offsets = [float(a) for a in sys.argv[1:]] or list(OFFSETS_M)
    # Outwards from the data file's offset, each fit starting from its nearest
    # neighbour's: the corridor residual has local minima a cold start falls into.
    home = float(base.oc_below_cg_m)
    fitted: dict[float, HybridIIIHeadNeck] = {}
    rows = []
    for offset in sorted(offsets, key=lambda a: (abs(a - home), a)):
        nearest = min(fitted, key=lambda a: abs(a - offset), default=None)
        start = base if nearest is None else fitted[nearest]
        head_neck = eqx.tree_at(lambda h: h.oc_below_cg_m, start, np.asarray(offset))
        row = {"oc_below_cg_m": offset}
        for mode in MODES:
            law, report = fit_branch(head_neck, mode)
            head_neck = with_branch(head_neck, mode, law)
            row[mode] = {
                "stiffness_N_m_rad": float(law.stiffness_N_m_rad),
                "cubic_stiffness_N_m_rad3": float(law.cubic_stiffness_N_m_rad3),
                "damping_N_m_s_rad": float(law.damping_N_m_s_rad),
                "return_fraction": float(law.return_fraction),
                "report": report,
            }
            print(f"oc {offset:.4f} {mode}: inside {report['inside_corridor']} {row[mode]}", flush=True)
        fitted[offset] = head_neck
        rows.append(row)
    rows.sort(key=lambda row: row["oc_below_cg_m"])
    OUT.mkdir(exist_ok=True)
    (OUT / "neck_fit.json").write_text(json.dumps({"fits": rows, "source": "49 CFR 572.33 corridors"}, indent=2))


if __name__ == "__main__":
    main()
