import helmetopt  # noqa: F401  (float64 on before any test builds arrays)
