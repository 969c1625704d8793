"""First look at the 3-D impactor (docs/model.md section 16): the five helmets over the 24 tests.

Every metric of every test; at 9.3 m/s, peak angular velocity over 30 ms, MPS95
(KTH-trained estimate), DAMAGE and HIC15 per location, the liquid helmet against the mean
of the four conventional ones. Nothing is tuned: every value is
the data files' (ASSUMED values at their nominal, not sampled over their priors).
Writes experiments/out/impactor3d_first_look.json.
"""

import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from helmetopt.scenarios.helmets import HELMETS
from helmetopt.scenarios.impactor3d_build import impactor3d_for_test, load_impactor3d_data
from helmetopt.scenarios.impactor3d_score import evaluate_impacts3d
from helmetopt.scenarios.matrix import load_test_matrix


def main():
    matrix = load_test_matrix()
    data = load_impactor3d_data()
    tests = list(range(matrix.num_tests))  # all 24, one vmapped call per helmet
    speeds = matrix.speed_m_s
    at_93 = [i * 3 + 2 for i in range(len(matrix.location_names))]
    evaluate = jax.jit(evaluate_impacts3d)
    out = {
        "locations": list(matrix.location_names),
        "tests": matrix.test_labels(),
        "compared_at_m_s": 9.3,
        "helmets": {},
    }
    for helmet in HELMETS:
        start = time.perf_counter()
        models = [impactor3d_for_test(matrix, i, helmet, data) for i in tests]
        stacked = jax.tree.map(lambda *leaves: jnp.stack(leaves), *models)
        metrics = jax.block_until_ready(evaluate(stacked, speeds))
        row = {
            key: np.asarray(value).tolist()
            for key, value in metrics.items()
            if key not in ("element_stroke_m", "element_force_N")
        }
        row["engaged_elements_over_100N"] = (np.asarray(metrics["element_force_N"]) > 100.0).sum(axis=1).tolist()
        row["max_element_stroke_m"] = np.asarray(metrics["element_stroke_m"]).max(axis=1).tolist()
        row["seconds"] = time.perf_counter() - start
        out["helmets"][helmet] = row
        print(helmet, f"{row['seconds']:.0f} s", flush=True)
    conventional = ("foam", "cone", "air", "beam")
    for key in ("peak_angular_velocity_rad_s", "mps95", "damage", "hic15"):
        liquid = np.asarray(out["helmets"]["liquid"][key])[at_93]
        others = np.mean([np.asarray(out["helmets"][h][key])[at_93] for h in conventional], axis=0)
        shell = [region == "shell" for region in matrix.location_regions]
        out[f"liquid_vs_conventional_{key}_percent"] = {
            "by_location": (100 * (liquid / others - 1)).tolist(),
            "mean_all": float(100 * np.mean(liquid / others - 1)),
            "mean_shell": float(100 * np.mean((liquid / others - 1)[shell])),
        }
    path = Path(__file__).parent / "out" / "impactor3d_first_look.json"
    path.write_text(json.dumps(out, indent=1))
    print(json.dumps({k: v for k, v in out.items() if k.startswith("liquid_vs")}, indent=1))


if __name__ == "__main__":
    main()
