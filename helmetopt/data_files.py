"""helmetopt's data files: the one place that reads and parses them.

The built-in files live in ``helmetopt/data/`` (each value with its provenance); a user
may pass a TOML file of the same layout. Models and scenarios take the parsed tables
(plain dicts) and never open a file themselves.
"""

import tomllib
from importlib import resources
from pathlib import Path

from ._validate import InputError


def builtin_text(name: str) -> str:
    """The text of the built-in data file ``helmetopt/data/<name>``."""
    return resources.files("helmetopt").joinpath("data", name).read_text()


def parse_toml(text: str, what: str) -> dict:
    """The tables of TOML ``text``; ``what`` names its source in the error."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"{what} is not valid TOML: {error}") from None


def read_toml(path: str | Path | None, builtin: str, what: str, hint: str) -> dict:
    """The tables of the TOML file at ``path``, or of the built-in ``builtin`` when
    ``path`` is None. ``what`` names the file in errors (``"test-matrix file"``);
    ``hint`` tells the user what to do if it is missing."""
    if path is None:
        return parse_toml(builtin_text(builtin), f"built-in {builtin}")
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise InputError(f"{what} {str(path)!r} not found; {hint}") from None
    return parse_toml(text, f"{what} {str(path)!r}")
