"""Input checks that name the bad value and the fix.

They run on concrete values at the boundaries (constructors called by users, the CLI,
config loading). Inside ``jit`` the values are tracers and the checks are skipped:
validation belongs where a person typed the number.
"""

from collections.abc import Sequence

import jax
import numpy as np
from jaxtyping import ArrayLike

from ._errors import InputError

Numbers = ArrayLike | Sequence[float]
"""What the checks (and the constructors that convert with ``np.asarray``) take: an
array, a number, or a list or tuple of numbers, as TOML and JSON give them."""


def _concrete(value: Numbers) -> np.ndarray | None:
    if isinstance(value, jax.core.Tracer):
        return None
    return np.asarray(value, dtype=float)


def require_finite(name: str, value: Numbers) -> None:
    """Raise :class:`InputError` if any entry of ``value`` is NaN or infinite."""
    array = _concrete(value)
    if array is not None and not np.all(np.isfinite(array)):
        raise InputError(f"{name} must be finite, got {_show(array)}")


def require_positive(name: str, value: Numbers, hint: str = "") -> None:
    """Raise :class:`InputError` unless every entry is finite and > 0."""
    require_finite(name, value)
    array = _concrete(value)
    if array is not None and not np.all(array > 0):
        raise InputError(f"{name} must be > 0, got {_show(array)}" + (f"; {hint}" if hint else ""))


def require_nonnegative(name: str, value: Numbers, hint: str = "") -> None:
    """Raise :class:`InputError` unless every entry is finite and >= 0."""
    require_finite(name, value)
    array = _concrete(value)
    if array is not None and not np.all(array >= 0):
        raise InputError(f"{name} must be >= 0, got {_show(array)}" + (f"; {hint}" if hint else ""))


def require_greater(name: str, value: Numbers, bound: float, hint: str = "") -> None:
    """Raise :class:`InputError` unless every entry is finite and > ``bound``."""
    require_finite(name, value)
    array = _concrete(value)
    if array is not None and not np.all(array > bound):
        raise InputError(f"{name} must be > {bound}, got {_show(array)}" + (f"; {hint}" if hint else ""))


def require_choice(name: str, value: str, allowed) -> None:
    """Raise :class:`InputError` unless ``value`` is one of ``allowed``."""
    allowed = list(allowed)
    if value not in allowed:
        raise InputError(f"unknown {name} {value!r}; choose one of: {', '.join(map(str, allowed))}")


def _show(array: np.ndarray) -> str:
    return repr(array.item()) if array.ndim == 0 else repr(array.tolist())
