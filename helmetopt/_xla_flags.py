"""XLA's CPU code generator for every helmetopt program, set before JAX starts its backend.

helmetopt's programs are long scans over small state vectors (a drop, an impactor test, a
3-D impact), whose compiled code is hundreds to thousands of small fused kernels. XLA's
MLIR fusion emitters, its CPU default, take 1.4 to 1.9 times as long to compile such
kernels as its earlier LLVM emitters, and the code they give runs no faster on these
programs (benchmarks/RESULTS.md, "XLA's CPU fusion emitters"): the optimiser's planar
step and a 3-D step compile in 53-70 % and 65 % of the time, at the same run time. So
the package asks for the earlier emitters (``--xla_cpu_use_fusion_emitters=false``)
unless the user's ``XLA_FLAGS`` already names that flag; it has no effect on GPUs, nor
in a process whose JAX backend started before helmetopt was imported.

Like :mod:`helmetopt._x64`, it imports no JAX: XLA reads ``XLA_FLAGS`` when the backend
starts, at the first array.
"""

import os

FUSION_EMITTERS_FLAG = "--xla_cpu_use_fusion_emitters"

if FUSION_EMITTERS_FLAG not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {FUSION_EMITTERS_FLAG}=false".strip()
