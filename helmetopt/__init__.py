"""helmetopt: a differentiable JAX optimizer for helmet energy absorbers.

Importing the package switches JAX to float64 (see ``helmetopt/_x64.py``) and picks
XLA's CPU code generator (``helmetopt/_xla_flags.py``). The names
below are loaded on first use, so that the command line starts without importing JAX.
"""

from . import _interrupt, _x64, _xla_flags  # noqa: F401  (both must run before any array is created)
from ._errors import InputError

_interrupt.install_at_start()  # the command line's Ctrl-C from its first line (exit 130)

_LAZY = {
    "HYBRID_III_HEAD_MASS_KG": "models",
    "THIM": "models",
    "AbstractHead": "models",
    "AbstractOrifice": "models",
    "AbstractPad": "models",
    "BottomingContact": "models",
    "ConstantForceOrifice": "models",
    "FluidDamper": "models",
    "KnotOrifice": "models",
    "RigidHead": "models",
    "DropImpact": "scenarios",
    "DropTrajectory": "scenarios",
}

__all__ = ["InputError", "__version__", *_LAZY]


def __getattr__(name: str):
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("helmetopt")
        except PackageNotFoundError:  # a source tree that was never installed
            return "unknown"
    if name in _LAZY:
        from importlib import import_module

        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
