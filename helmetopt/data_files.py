"""helmetopt's data files: the one place that reads and parses them.

The built-in files live in ``helmetopt/data/`` (each value with its provenance); a user
may pass a TOML file of the same layout. Models and scenarios take the parsed tables
(plain dicts) and never open a file themselves.
"""

from importlib import resources
from pathlib import Path

from . import _schema

MAX_DATA_BYTES = 2**20
"""Largest user data file (a test matrix, a neck) read [bytes]; the built-in matrix is 7 kB."""


def builtin_text(name: str) -> str:
    """The text of the built-in data file ``helmetopt/data/<name>``."""
    return resources.files("helmetopt").joinpath("data", name).read_text()


def parse_toml(text: str, what: str) -> dict:
    """The tables of TOML ``text``; ``what`` names its source in the error. Its nesting
    and digit runs are bounded before it is parsed (:func:`helmetopt._schema.check_structure`)."""
    return _schema.parse_toml(text, what)


def read_toml(path: str | Path | None, builtin: str, what: str, hint: str) -> dict:
    """The tables of the TOML file at ``path``, or of the built-in ``builtin`` when
    ``path`` is None. ``what`` names the file in errors (``"test-matrix file"``);
    ``hint`` tells the user what to do if it is missing."""
    if path is None:
        return parse_toml(builtin_text(builtin), f"built-in {builtin}")
    return _schema.load_toml(path, what, MAX_DATA_BYTES, hint)
