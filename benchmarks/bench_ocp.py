"""JAX batched solve vs CasADi/IPOPT sequential on the paper's 12 cases, same run.

For each objective of the ``wellposed`` formulation: the 12 cases (v0 in {5.5, 7.4,
9.3} m/s x D in {50, 30} mm x A-P, L-R) in one vmapped JAX call (timed with and without
compilation), then one IPOPT solve per case; objective, t_f and force profiles are
compared. The ``paper`` formulation is solved by both to record its collapse.

Run: python benchmarks/bench_ocp.py [--nodes 40]  (writes benchmarks/out/bench_ocp.json)
"""

import argparse
import json
import pathlib
import platform
import time

import jax
import numpy as np

import helmetopt  # noqa: F401  (float64)
from helmetopt.io.jsonable import to_jsonable
from helmetopt.optimize.casadi_ref import solve_casadi
from helmetopt.optimize.ocp import ForceOCP, paper_cases
from helmetopt.optimize.ocp_variants import Delta, Elastic, Paper, WellPosed

OUT = pathlib.Path(__file__).resolve().parent / "out" / "bench_ocp.json"
LABELS = [f"{d} {v} m/s {int(s * 1e3)} mm" for d in ("ap", "lr") for s in (0.05, 0.03) for v in (5.5, 7.4, 9.3)]


def _timed(function, *args):
    start = time.perf_counter()
    result = jax.block_until_ready(function(*args))
    return result, time.perf_counter() - start


def compare(problem: ForceOCP, cases) -> dict:
    ours, first_s = _timed(problem.solve_batch, cases)
    ours, jax_s = _timed(problem.solve_batch, cases)
    start = time.perf_counter()
    theirs = [solve_casadi(problem, jax.tree.map(lambda leaf: leaf[i], cases)) for i in range(len(LABELS))]
    casadi_s = time.perf_counter() - start
    rows = []
    for i, label in enumerate(LABELS):
        reference = theirs[i]
        force_l2 = np.linalg.norm(ours.force_N[i] - reference.force_N) / np.linalg.norm(reference.force_N)
        rows.append(
            {
                "case": label,
                "jax_objective_m": ours.objective_m[i],
                "casadi_objective_m": reference.objective_m,
                "objective_rel_diff": ours.objective_m[i] / reference.objective_m - 1,
                "jax_t_f_s": ours.final_time_s[i],
                "casadi_t_f_s": reference.final_time_s,
                "force_rel_l2_diff": force_l2,
                "creep_bound_m": reference.creep_bound_m,
                "constant_force_objective_m": reference.constant_force_objective_m,
                "jax_converged": ours.converged[i],
                "casadi_converged": reference.converged,
                "jax_degenerate": ours.degenerate[i],
                "casadi_degenerate": reference.degenerate,
            }
        )
    return {
        "formulation": problem.formulation.name,
        "objective": problem.objective.name,
        "jax_batched_first_call_s": first_s,
        "jax_batched_s": jax_s,
        "casadi_sequential_s": casadi_s,
        "max_abs_objective_rel_diff": max(abs(float(r["objective_rel_diff"])) for r in rows),
        "max_force_rel_l2_diff": max(float(r["force_rel_l2_diff"]) for r in rows),
        "cases": rows,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--nodes", type=int, default=40)
    args = parser.parse_args()
    cases = paper_cases()
    runs = [
        compare(ForceOCP(formulation=formulation, objective=objective, num_intervals=args.nodes), cases)
        for formulation, objective in [(WellPosed(), Elastic()), (WellPosed(), Delta()), (Paper(), Delta())]
    ]
    record = {
        "nodes": args.nodes,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "jax": jax.__version__,
            "device": str(jax.devices()[0]),
        },
        "runs": runs,
    }
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(to_jsonable(record), indent=2) + "\n")
    for run in runs:
        print(
            f"{run['formulation']:9s} {run['objective']:7s} JAX batched {run['jax_batched_s']:.1f} s "
            f"(first call {run['jax_batched_first_call_s']:.1f} s), "
            f"CasADi sequential {run['casadi_sequential_s']:.1f} s, "
            f"max |objective diff| {100 * run['max_abs_objective_rel_diff']:.3f} %, "
            f"max force L2 diff {100 * run['max_force_rel_l2_diff']:.2f} %"
        )


if __name__ == "__main__":
    main()
