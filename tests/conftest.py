import os

# In-process CLI calls keep the user's compilation cache out of the suite (tests of the
# cache give it a temporary folder).
os.environ.setdefault("HELMETOPT_NO_CACHE", "1")

import helmetopt  # noqa: E402, F401  (float64 on before any test builds arrays)
