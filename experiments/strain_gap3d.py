"""The liquid-vs-conventional gap in the 3-D impactor, by mechanism and over the priors.

The gap: 100 (liquid / mean of the four conventional helmets - 1) per location at
9.3 m/s, averaged over all 8 locations and over the shell locations (C, D, F, R), of
MPS95 (the KTH-trained strain network's estimate), DAMAGE and peak angular velocity
(30 ms), as experiments/impactor3d_first_look.py measures it (negative: the liquid
helmet is lower; the paper's MPS95: -27.6 % all, -35.7 % shell, from FE). Two parts
(docs/strain_results.md, "The 3-D impactor"):

1. Decomposition: the nominal 3-D model, then each mechanism switched off on its own:
   - 3-D geometry: every location's ram travel horizontal (elevation 0) and its line
     offset straight down from the CG, so vector and lever lie in the vertical plane
     through the travel (the planar model's picture; the mid-sagittal symmetry plane
     at front and rear);
   - shell rotation and inertia: the shell turns with the head
     (:class:`ShellRotationLocked`: its rotational inertia rides with the head's, its
     translation stays free on the liner), so the helmet cannot rotate on its liner;
   - liner shear: every element's shear stiffness and damping zero;
   - multi-element engagement: one element on the impact line (where the line enters
     the head surface, axis along the travel) with the planar model's pad of the test
     (the whole engaged liner's law) and 1 / share of an element's shear, instead of
     the 25 elements;
   - large rotations: not separable (every use of an orientation goes through R(q);
     a small-angle twin would be a second model), so not switched: the peak head
     rotation is reported instead.
2. Band: ``--draws`` draws (uniform; log-uniform for the wide ranges) of every
   ASSUMED value of helmetopt/data/nfl_impactor3d.toml within its documented prior
   (:func:`draw_data`); the planar matrix's values (ram, shell and facemask laws,
   eccentricities, facemask shares) stay at their calibrated nominal. No recalibration:
   the 3-D model has no calibration of its own. Median and 5th-95th percentiles.

Nothing is tuned to the paper. Writes experiments/out/strain_gap3d.json and .md.
Run: python experiments/strain_gap3d.py [--draws N] [--decomposition-from JSON] (on the
busy shared 2-core host: the decomposition ~14 min, nearly all of it 15 compiles; the
band ~6 min of compiles, then 2-5 s a draw).
"""

import argparse
import copy
import dataclasses
import json
import sys
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import helmetopt  # noqa: F401
from helmetopt.models.liner import LinerElements
from helmetopt.models.rigid_body import RotationState
from helmetopt.scenarios.helmets import CONVENTIONAL_HELMETS, HELMETS, helmet_pads
from helmetopt.scenarios.impactor3d import Impactor3D
from helmetopt.scenarios.impactor3d_build import (
    element_share,
    impactor3d_for_test,
    load_impactor3d_data,
    strike_point,
)
from helmetopt.scenarios.impactor3d_score import evaluate_impacts3d
from helmetopt.scenarios.matrix import load_test_matrix

OUT = Path(__file__).parent / "out"
KEYS = ("mps95", "damage", "peak_angular_velocity_rad_s")
PAPER_MPS95 = {"all": -27.6, "shell": -35.7}
SPEED_M_S = 9.3
EVALUATE = jax.jit(evaluate_impacts3d)


def _log(message: str) -> None:
    print(f"[strain_gap3d] {message}", file=sys.stderr, flush=True)


class ShellRotationLocked(Impactor3D):
    """The 3-D impactor with the shell's rotation slaved to the head's: the shell's
    orientation and angular velocity are the head's (its own rotation state is held
    still and ignored), its torques act on the head, and ``head_inertia_kg_m2`` is to
    hold the head's plus the shell's tensor about the shell's CG (:func:`locked`). The
    shell still translates on the liner; total linear and angular momentum are kept."""

    def _slaved(self, y):
        return eqx.tree_at(lambda s: s.shell.rotation, y, y.head_rotation)

    def _ram_contacts(self, y, rotations=None):
        return super()._ram_contacts(self._slaved(y), rotations)

    def _liner_kinematics(self, y, rotations=None):
        return super()._liner_kinematics(self._slaved(y), rotations)

    def _loads(self, y):
        loads = dict(super()._loads(self._slaved(y)))
        loads["head_torque_N_m"] = loads["head_torque_N_m"] + loads["shell_torque_N_m"]
        loads["shell_torque_N_m"] = jnp.zeros(3)
        return loads

    def rate(self, y, loads):
        rate = super().rate(self._slaved(y), loads)
        still = RotationState(jnp.zeros(4), jnp.zeros(3))
        return eqx.tree_at(lambda s: s.shell.rotation, rate, still)


def locked(model: Impactor3D) -> ShellRotationLocked:
    """``model`` with the shell's rotation slaved to the head's."""
    fields = {f.name: getattr(model, f.name) for f in dataclasses.fields(model)}
    fields["head_inertia_kg_m2"] = model.head_inertia_kg_m2 + model.shell.inertia_kg_m2
    return ShellRotationLocked(**fields)


def without_shear(model: Impactor3D) -> Impactor3D:
    """``model`` with every liner element's shear law zero."""
    liner = eqx.tree_at(
        lambda lin: (lin.shear_stiffness_N_m, lin.shear_damping_N_s_m),
        model.liner,
        (jnp.zeros_like(model.liner.shear_stiffness_N_m), jnp.zeros_like(model.liner.shear_damping_N_s_m)),
    )
    return eqx.tree_at(lambda m: m.liner, model, liner)


def one_element(model: Impactor3D, matrix, index: int, helmet: str, data: dict) -> Impactor3D:
    """``model`` with its liner replaced by one element on the impact line: at the
    point where the line enters the head surface, its axis against the ram's travel,
    the planar model's pad of test ``index`` (the whole engaged liner) and the shear of
    the elements that pad stands for (an element's over its share)."""
    g = model.geometry
    point = strike_point(
        np.asarray(g.direction),
        np.asarray(g.strike_point_m),
        np.asarray(data["head"]["surface_semi_axes_m"], float),
        np.asarray(data["head"]["surface_centre_m"], float),
    )
    pads = helmet_pads(helmet, matrix)
    pad = jax.tree.map(lambda leaf: leaf[index : index + 1] if eqx.is_array(leaf) else leaf, pads)
    share = element_share(matrix, data)
    liner = LinerElements(
        head_points_m=point[None, :],
        normals=-np.asarray(g.direction)[None, :],
        pads=pad,
        shear_stiffness_N_m=float(data["liner"]["shear_stiffness_N_m"]) / share,
        shear_damping_N_s_m=float(data["liner"]["shear_damping_N_s_m"]) / share,
    )
    return eqx.tree_at(lambda m: m.liner, model, liner)


def in_plane_data(data: dict) -> dict:
    """The data with every location's travel horizontal and its offset straight down."""
    data = copy.deepcopy(data)
    for row in data["location"]:
        row["elevation_deg"] = 0.0
        row["offset_direction"] = [0.0, 0.0, -1.0]
    return data


def _log_uniform(rng, low, high):
    return float(np.exp(rng.uniform(np.log(low), np.log(high))))


def _tilted(rng, vector, max_deg: float) -> list:
    """``vector`` (unit) turned by up to ``max_deg`` about a random axis across it."""
    v = np.asarray(vector, float) / np.linalg.norm(vector)
    axis = np.cross(v, rng.normal(size=3))
    axis = axis / np.linalg.norm(axis)
    angle = np.radians(rng.uniform(0.0, max_deg))
    return (v * np.cos(angle) + np.cross(axis, v) * np.sin(angle)).tolist()


def draw_data(rng: np.random.Generator, nominal: dict) -> tuple[dict, dict]:
    """One draw of every ASSUMED value of nfl_impactor3d.toml within the prior its
    comment gives, and the drawn scalars (for the record)."""
    data = copy.deepcopy(nominal)
    head, shell, neck, liner = data["head"], data["shell"], data["neck"], data["liner"]
    inertia = np.diag(rng.uniform(0.014, 0.026, size=3))
    inertia[0, 2] = inertia[2, 0] = rng.uniform(-0.002, 0.002)
    head["inertia_kg_m2"] = inertia.tolist()
    head["surface_semi_axes_m"] = (np.asarray(head["surface_semi_axes_m"]) * rng.uniform(0.9, 1.1, size=3)).tolist()
    head["surface_centre_m"] = [0.0, 0.0, rng.uniform(0.0, 0.04)]
    shell["inertia_ratio_minus_one"] = rng.uniform(0.8, 1.6)
    shell["liner_and_shell_m"] = rng.uniform(0.04, 0.055)
    shell["contact_radius_m"] = rng.uniform(0.08, 0.15)
    neck["axial_stiffness_N_m"] = _log_uniform(rng, 1e5, 1e6)
    neck["axial_damping_N_s_m"] = rng.uniform(200.0, 800.0)
    torsion_factor = _log_uniform(rng, 0.5, 2.0)
    for key in ("stiffness_N_m_rad", "cubic_stiffness_N_m_rad3", "damping_N_m_s_rad"):
        neck["torsion"][key] = neck["torsion"][key] * torsion_factor
    liner["element_area_m2"] = rng.uniform(2e-3, 5e-3)
    liner["shear_stiffness_N_m"] = _log_uniform(rng, 1e3, 2e4)
    liner["shear_damping_N_s_m"] = _log_uniform(rng, 5.0, 50.0)
    for row in data["location"]:
        row["elevation_deg"] = row["elevation_deg"] + rng.uniform(-15.0, 15.0)
        row["offset_direction"] = _tilted(rng, row["offset_direction"], 30.0)
    drawn = {
        "head_Ixx_kg_m2": inertia[0, 0],
        "head_Iyy_kg_m2": inertia[1, 1],
        "head_Izz_kg_m2": inertia[2, 2],
        "head_Ixz_kg_m2": inertia[0, 2],
        "surface_centre_height_m": head["surface_centre_m"][2],
        "shell_inertia_ratio_minus_one": shell["inertia_ratio_minus_one"],
        "liner_and_shell_m": shell["liner_and_shell_m"],
        "contact_radius_m": shell["contact_radius_m"],
        "neck_axial_stiffness_N_m": neck["axial_stiffness_N_m"],
        "neck_axial_damping_N_s_m": neck["axial_damping_N_s_m"],
        "neck_torsion_factor": torsion_factor,
        "element_area_m2": liner["element_area_m2"],
        "shear_stiffness_N_m": liner["shear_stiffness_N_m"],
        "shear_damping_N_s_m": liner["shear_damping_N_s_m"],
    }
    return data, {k: float(v) for k, v in drawn.items()}


def tests_at_speed(matrix) -> list[int]:
    """One test per location (location-major order) at :data:`SPEED_M_S`."""
    speeds = np.asarray(matrix.speed_m_s)
    return [int(i) for i in np.flatnonzero(np.isclose(speeds, SPEED_M_S))]


def measure(matrix, data: dict, variant=None) -> dict:
    """Per helmet, the metrics (:data:`KEYS`, ``succeeded``) of the 9.3 m/s tests, each
    model passed through ``variant(model, index, helmet)`` if given."""
    tests = tests_at_speed(matrix)
    speeds = jnp.asarray(matrix.speed_m_s)[jnp.asarray(tests)]
    out = {}
    for helmet in HELMETS:
        models = [impactor3d_for_test(matrix, i, helmet, data) for i in tests]
        if variant is not None:
            models = [variant(m, i, helmet) for m, i in zip(models, tests, strict=True)]
        stacked = jax.tree.map(lambda *leaves: jnp.stack(leaves), *models)
        metrics = EVALUATE(stacked, speeds)
        out[helmet] = {key: np.asarray(metrics[key]) for key in (*KEYS, "succeeded")}
    return out


def gap(measured: dict, shell: np.ndarray) -> dict:
    """Liquid vs the conventional mean [%] per metric: by location, all, shell."""
    result = {}
    for key in KEYS:
        liquid = measured["liquid"][key]
        others = np.mean([measured[h][key] for h in CONVENTIONAL_HELMETS], axis=0)
        ratio = 100.0 * (liquid / others - 1.0)
        result[key] = {
            "by_location": ratio.tolist(),
            "all": float(np.mean(ratio)),
            "shell": float(np.mean(ratio[shell])),
        }
    result["all_succeeded"] = bool(all(np.all(measured[h]["succeeded"]) for h in HELMETS))
    return result


def decomposition(matrix, data: dict, shell: np.ndarray) -> dict:
    variants = {
        "nominal 3-D model": (data, None),
        "3-D geometry off (travel and lever in one vertical plane)": (in_plane_data(data), None),
        "shell rotation off (shell turns with the head, its inertia on the head)": (
            data,
            lambda m, i, h: locked(m),
        ),
        "liner shear off": (data, lambda m, i, h: without_shear(m)),
        "multi-element engagement off (one element, the planar pad)": (
            data,
            lambda m, i, h: one_element(m, matrix, i, h, data),
        ),
    }
    rows = {}
    for name, (variant_data, variant) in variants.items():
        start = time.perf_counter()
        rows[name] = gap(measure(matrix, variant_data, variant), shell)
        _log(f"{name}: {time.perf_counter() - start:.0f} s")
    return rows


def band(matrix, data: dict, shell: np.ndarray, draws: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    samples, drawn = [], []
    start = time.perf_counter()
    for k in range(draws):
        sample_data, values = draw_data(rng, data)
        samples.append(gap(measure(matrix, sample_data), shell))
        drawn.append(values)
        if k in (0, 9) or (k + 1) % 20 == 0:
            _log(f"draw {k + 1}/{draws}: {time.perf_counter() - start:.0f} s")
    summary = {}
    for key in KEYS:
        for group in ("all", "shell"):
            values = np.asarray([s[key][group] for s in samples])
            summary[f"{key}/{group}"] = {
                "median": float(np.median(values)),
                "p5": float(np.percentile(values, 5)),
                "p95": float(np.percentile(values, 95)),
                "min": float(values.min()),
                "max": float(values.max()),
            }
    return {
        "draws": draws,
        "seed": seed,
        "seconds": time.perf_counter() - start,
        "failed_draws": int(sum(not s["all_succeeded"] for s in samples)),
        "summary": summary,
        "samples": samples,
        "drawn_values": drawn,
    }


def rank_correlations(band_result: dict) -> dict:
    """Spearman rank correlation of each drawn value with each measure's gap (all and
    shell locations): what moves the band."""
    from scipy.stats import spearmanr

    drawn = band_result["drawn_values"]
    samples = band_result["samples"]
    table = {}
    for name in drawn[0]:
        values = [d[name] for d in drawn]
        table[name] = {
            f"{key}/{group}": float(spearmanr(values, [s[key][group] for s in samples]).statistic)
            for key in KEYS
            for group in ("all", "shell")
        }
    return table


def markdown(result: dict) -> str:
    names = {"mps95": "MPS95", "damage": "DAMAGE", "peak_angular_velocity_rad_s": "peak omega"}
    lines = [
        "# The liquid-vs-conventional gap in 3-D (experiments/strain_gap3d.py)",
        "",
        "100 (liquid / mean of foam, cone, air, beam - 1) at 9.3 m/s, mean over all 8 locations and over the "
        "shell locations C, D, F, R (negative: liquid lower). Paper (FE MPS95): -27.6 % all, -35.7 % shell.",
        "",
        "## Decomposition (each mechanism switched off on its own)",
        "",
        "| model | " + " | ".join(f"{names[k]} all | {names[k]} shell" for k in KEYS) + " |",
        "|---|" + "---|" * (2 * len(KEYS)),
    ]
    for name, row in result["decomposition"].items():
        cells = " | ".join(f"{row[k]['all']:+.1f} % | {row[k]['shell']:+.1f} %" for k in KEYS)
        lines.append(f"| {name} | {cells} |")
    lines += [
        "",
        "Large rotations: not separable (every orientation goes through R(q); a small-angle twin would be a "
        "second model), not switched.",
    ]
    if "band" in result:
        b = result["band"]
        lines += [
            "",
            f"## Band over the priors of the ASSUMED 3-D values ({b['draws']} draws, seed {b['seed']}, "
            f"{b['failed_draws']} with a failed solve)",
            "",
            "| measure | group | nominal | median | 5th-95th percentile | min-max | paper (MPS95) inside |",
            "|---|---|---|---|---|---|---|",
        ]
        nominal = result["decomposition"]["nominal 3-D model"]
        for key in KEYS:
            for group in ("all", "shell"):
                s = b["summary"][f"{key}/{group}"]
                inside = ""
                if key == "mps95":
                    inside = "yes" if s["p5"] <= PAPER_MPS95[group] <= s["p95"] else "no"
                lines.append(
                    f"| {names[key]} | {group} | {nominal[key][group]:+.1f} % | {s['median']:+.1f} % | "
                    f"{s['p5']:+.1f} to {s['p95']:+.1f} % | {s['min']:+.1f} to {s['max']:+.1f} % | {inside} |"
                )
        columns = [f"{key}/{group}" for key in KEYS for group in ("all", "shell")]
        lines += [
            "",
            "## What moves the band (Spearman rank correlation of the drawn value with the gap)",
            "",
            "| ASSUMED value | " + " | ".join(f"{names[c.split('/')[0]]} {c.split('/')[1]}" for c in columns) + " |",
            "|---|" + "---|" * len(columns),
        ]
        for name, row in rank_correlations(b).items():
            lines.append(f"| {name} | " + " | ".join(f"{row[c]:+.2f}" for c in columns) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=200, help="prior draws for the band (0: decomposition only)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--name", default="strain_gap3d", help="output file stem in experiments/out")
    parser.add_argument(
        "--decomposition-from", type=Path, help="a previous run's JSON: take its decomposition instead of rerunning it"
    )
    parser.add_argument("--render", type=Path, help="only write the markdown of this run's JSON")
    args = parser.parse_args(argv)
    if args.render is not None:
        result = json.loads(args.render.read_text())
        args.render.with_suffix(".md").write_text(markdown(result))
        print(markdown(result))
        return
    matrix = load_test_matrix()
    data = load_impactor3d_data()
    regions = [matrix.location_regions[int(matrix.location_index[i])] for i in tests_at_speed(matrix)]
    shell = np.asarray([region == "shell" for region in regions])
    result = {"locations": list(matrix.location_names), "speed_m_s": SPEED_M_S, "paper_mps95_percent": PAPER_MPS95}
    if args.decomposition_from is not None:
        previous = json.loads(args.decomposition_from.read_text())
        result["decomposition"] = previous["decomposition"]
        result["decomposition_from"] = str(args.decomposition_from)
    else:
        result["decomposition"] = decomposition(matrix, data, shell)
    if args.draws > 0:
        result["band"] = band(matrix, data, shell, args.draws, args.seed)
    OUT.mkdir(exist_ok=True)
    (OUT / f"{args.name}.json").write_text(json.dumps(result, indent=1))
    (OUT / f"{args.name}.md").write_text(markdown(result))
    print(markdown(result))


if __name__ == "__main__":
    main()
