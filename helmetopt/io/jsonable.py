"""Plain JSON values from arrays and numpy scalars, for every JSON the package writes
(the CLI's output, design.json)."""

import math

import numpy as np


def to_jsonable(value):
    """Convert arrays and numpy scalars to plain JSON types (NaN/inf become null)."""
    if isinstance(value, dict):
        return {key: to_jsonable(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(item) for item in value]
    if hasattr(value, "shape") or isinstance(value, np.generic):
        array = np.asarray(value)
        if array.dtype == bool:
            return array.tolist()
        return to_jsonable(array.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
