"""Turn on float64 before any helmetopt array is created.

The stiff skull-brain coupling (k1 ~ 1e6-1e7 N/m against orifice areas ~1e-5 m^2)
and the tight energy-balance checks need double precision; JAX defaults to float32.
Importing :mod:`helmetopt` runs this module, so every user gets float64 without
setting ``JAX_ENABLE_X64`` themselves.

It imports no JAX itself, so that ``helmetopt --help`` starts in a fraction of a
second: if JAX is not loaded yet, the environment variable that JAX reads when it is
first imported is set; if it is, the flag is switched directly.
"""

import os
import sys

if "jax" in sys.modules:
    sys.modules["jax"].config.update("jax_enable_x64", True)
else:
    os.environ["JAX_ENABLE_X64"] = "1"
