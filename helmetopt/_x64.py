"""Turn on float64 before any helmetopt array is created.

The stiff skull-brain coupling (k1 ~ 1e6-1e7 N/m against orifice areas ~1e-5 m^2)
and the tight energy-balance checks need double precision; JAX defaults to float32.
Importing :mod:`helmetopt` runs this module, so every user gets float64 without
setting ``JAX_ENABLE_X64`` themselves.
"""

import jax

jax.config.update("jax_enable_x64", True)
