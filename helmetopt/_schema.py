"""Declarative schemas of helmetopt's input files, and the guards that run before a file
is parsed.

A :class:`Field` says what one key holds: its type, its unit, the range ``[low, high]``
it must lie in (a :class:`Bound`, with whether the range is *physical*, beyond any
helmet test, or *numeric*, where the computation stops being meaningful, and why), its
choices, and whether it is required. A :class:`Table` is a set of fields and nested
tables. :func:`check_table` walks a parsed file against its table and raises a one-line
:class:`~helmetopt._errors.InputError` at the first entry that breaks it, naming the entry
(``[robust] seed``), the value and the range with its reason; an unknown key is refused
with the nearest valid name (:mod:`difflib`). Cross-field contradictions are each
reader's own (they name both values).

Before any parser runs, :func:`read_text` takes only a regular file (not ``/dev/zero``, a
folder or a pipe) of at most a bounded size, and :func:`check_structure` bounds the
nesting depth and the length of any digit run of JSON or TOML text, so that neither
``json`` nor ``tomllib`` can recurse past Python's stack or meet an integer of
thousands of digits (``int`` refuses those beyond 4300 with a ``ValueError``).

Pure Python, no JAX: the readers check a file before anything compiles.
"""

import dataclasses
import difflib
import itertools
import json
import math
import os
import re
import stat
import tomllib
from pathlib import Path

from ._errors import InputError
from ._plausibility import RANGES

MAX_DEPTH = 32
"""Deepest nesting of ``[`` and ``{`` taken in a JSON or TOML file (numeric: the deepest
file helmetopt writes nests 5 levels; Python's parsers recurse once per level)."""
MAX_DIGITS = 100
"""Longest run of digits taken outside strings (numeric: a double carries 17 significant
digits; ``int`` refuses over 4300, and a run of 100 already parses to a value no
range here admits)."""
MAX_TEXT_BYTES = 16 * 2**20
"""Largest JSON or TOML input file [bytes] (a design.json of an optimisation is ~50 kB)."""
MAX_NAME = 32
IDENTIFIER = re.compile(r"[A-Za-z0-9_-]{1,%d}" % MAX_NAME)
"""Names that reach another format (a keyword deck's title and comment lines, a CSV
cell, a file name): 1 to :data:`MAX_NAME` letters, digits, ``_`` and ``-``, so that a
deck's lines stay within LS-DYNA's 80 columns."""


def require_identifier(what: str, name) -> str:
    """``name`` if it is an :data:`IDENTIFIER`, else :class:`InputError` naming ``what``:
    the writers of keyword decks, CSV files and file names refuse what they cannot
    represent rather than escape it."""
    if not isinstance(name, str) or not IDENTIFIER.fullmatch(name):
        raise InputError(
            f"{what} {_show(name)} must be a name of 1 to {MAX_NAME} letters, digits, '_' and '-' "
            "(it is written into keyword decks, CSV files and file names)"
        )
    return name


@dataclasses.dataclass(frozen=True)
class Bound:
    """``low <= value <= high`` in ``unit``; ``basis`` is ``"physical"`` (no helmet test
    has a value outside) or ``"numeric"`` (outside, the computation is meaningless or
    overflows), ``why`` the reason. ``off``: a value outside the range that means
    "off" or "automatic" (``0``). ``low_open``: ``low`` itself excluded."""

    low: float
    high: float
    unit: str
    basis: str
    why: str
    off: float | None = None
    low_open: bool = False

    def __post_init__(self):
        if self.basis not in ("physical", "numeric"):
            raise ValueError(f"bound basis must be physical or numeric, got {self.basis!r}")

    @classmethod
    def plausible(cls, quantity: str, off: float | None = None) -> "Bound":
        """The range of :data:`helmetopt._plausibility.RANGES` ``[quantity]``."""
        r = RANGES[quantity]
        return cls(r.low, r.high, r.unit, "physical", r.reason, off)

    def holds(self, value: float) -> bool:
        if self.off is not None and value == self.off:
            return True
        above = value > self.low if self.low_open else value >= self.low
        return bool(above and value <= self.high)

    def text(self) -> str:
        """``[0.002, 0.15] m`` (``(0, 1]`` when ``low`` is excluded)."""
        unit = f" {self.unit}" if self.unit and self.unit != "[-]" else ""
        off = f", or {self.off:g} (off or automatic)" if self.off is not None else ""
        return f"{'(' if self.low_open else '['}{_num(self.low)}, {_num(self.high)}]{unit}{off}"


def _num(value) -> str:
    return str(value) if isinstance(value, int) else f"{value:g}"


@dataclasses.dataclass(frozen=True)
class Field:
    """One key. ``kind``: ``float``, ``int``, ``bool``, ``str`` (``identifier``: a name
    of :data:`IDENTIFIER`), ``table`` (a mapping of names to ``float``), ``array`` (a
    number, or lists or a mapping of names to them, nested at most 2 deep), ``any``.
    ``many``: a list of ``kind`` of ``items`` ``(least, most)`` entries (``None``: a
    single value). ``bound`` applies to each number; ``choices`` to each string."""

    name: str
    kind: str
    doc: str = ""
    bound: Bound | None = None
    choices: tuple = ()
    required: bool = False
    many: tuple[int, int] | None = None
    slips: str = ""
    """A quantity of :data:`helmetopt._plausibility.RANGES` whose unit slips are hinted."""

    def check(self, value, entry: str) -> None:
        """Raise :class:`InputError` ``"{entry} ..."`` unless ``value`` fits."""
        value = _plain(value)
        if self.many is not None:
            least, most = self.many
            if not isinstance(value, (list, tuple)):
                raise InputError(f"{entry} must be a list of {self._words()}, got {_show(value)}")
            if not least <= len(value) <= most:
                raise InputError(f"{entry} must hold {least} to {most} entries, got {len(value)}")
            for i, item in enumerate(value):
                self._one(item, f"{entry}[{i}]")
        else:
            self._one(value, entry)

    def _words(self) -> str:
        return {
            "float": "numbers",
            "int": "whole numbers",
            "bool": "true/false",
            "str": "strings",
            "identifier": "names",
            "table": "tables",
            "array": "numbers",
            "any": "values",
        }[self.kind]

    def _one(self, value, entry: str) -> None:
        value, kind = _plain(value), self.kind
        if kind == "any":
            return
        if kind == "bool":
            if not isinstance(value, bool):
                raise InputError(f"{entry} must be true or false, got {_show(value)}")
            return
        if kind in ("str", "identifier"):
            if not isinstance(value, str):
                raise InputError(f"{entry} must be a string, got {_show(value)}")
            if kind == "identifier":
                require_identifier(entry, value)
            if self.choices and value not in self.choices:
                raise InputError(
                    f"{entry} is {_show(value)}; choose one of: {', '.join(self.choices)}{_near(value, self.choices)}"
                )
            return
        if kind == "array":
            _array(value, entry, self.bound, self.slips, 0)
            return
        if kind == "table":
            if not isinstance(value, dict):
                raise InputError(f"{entry} must be a table, e.g. {{name = 1.0}}, got {_show(value)}")
            for key, item in value.items():
                if self.choices and key not in self.choices:
                    raise InputError(
                        f"{entry} key {key!r} is unknown; choose from: {', '.join(self.choices)}"
                        + _near(key, self.choices)
                    )
                _number(item, f"{entry}.{key}", float, self.bound, self.slips)
            return
        _number(value, entry, int if kind == "int" else float, self.bound, self.slips)

    def describe(self) -> str:
        """The field's type and range, as the configuration reference lists them."""
        shape = ""
        if self.many:
            least, most = self.many
            shape = f"list of {least} " if least == most else f"list ({least}-{most}) of "
        words = {"float": "number", "int": "integer", "table": "table of numbers", "array": "numbers"}.get(
            self.kind, self.kind
        )
        text = shape + words
        if self.bound is not None:
            text += f" in {self.bound.text()} ({self.bound.basis}: {self.bound.why})"
        if self.choices:
            text += f", one of {', '.join(map(str, self.choices))}"
        return text


def _plain(value):
    """A NumPy array or scalar as the lists and numbers JSON gives (Python callers pass
    them), anything else as it is."""
    return value.tolist() if hasattr(value, "tolist") and hasattr(value, "dtype") else value


def _array(value, entry: str, bound, slips: str, depth: int) -> None:
    value = _plain(value)
    if isinstance(value, (list, tuple, dict)):
        if depth == 2:
            raise InputError(f"{entry} nests too deep: give a number, a list, or one list per location")
        items = value.items() if isinstance(value, dict) else enumerate(value)
        for key, item in items:
            if isinstance(key, str):
                require_identifier(f"{entry} location", key)
            _array(item, f"{entry}[{key if isinstance(key, int) else repr(key)}]", bound, slips, depth + 1)
        return
    _number(value, entry, float, bound, slips)


def _number(value, entry: str, kind, bound: Bound | None, slips: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and not isinstance(value, int)):
        words = "a whole number" if kind is int else "a number"
        raise InputError(f"{entry} must be {words}, got {_show(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise InputError(f"{entry} must be finite, got {value!r}")
    if bound is not None and not bound.holds(value):
        shown = str(value) if isinstance(value, int) and abs(value) < 10**15 else f"{value:g}"
        message = f"{entry} = {shown} is outside {bound.text()} ({bound.basis}: {bound.why})"
        if slips:
            r = RANGES[slips]
            for unit, factor in r.slips:
                if r.low <= value * factor <= r.high:
                    message += f"; did you mean {value * factor:.4g} {r.unit} ({value:g} {unit})?"
                    break
        raise InputError(message)


@dataclasses.dataclass(frozen=True)
class Table:
    """A table of ``fields`` and nested ``tables`` (by key). ``many``: an array of
    such tables (``[[location]]``) of ``(least, most)`` entries. ``extra``: keys
    beyond these are taken as they are (a design file's metadata), except near-misses
    of a field's name, which are refused as typos."""

    name: str
    fields: tuple[Field, ...] = ()
    tables: tuple["Table", ...] = ()
    required: bool = False
    many: tuple[int, int] | None = None
    extra: bool = False
    doc: str = ""
    each: "Table | None" = None
    """A table of named tables, each of this layout (``[scenarios.<name>]``): then
    ``fields`` and ``tables`` are empty and any name is taken."""

    def keys(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields) + tuple(t.name for t in self.tables)

    def field(self, name: str) -> Field:
        return next(f for f in self.fields if f.name == name)


def check_table(data, table: Table, where: str, label: str = "", json_style: bool = False) -> None:
    """Raise a one-line :class:`InputError` ``"{where}: {entry} ..."`` at the first entry
    of ``data`` (a parsed JSON or TOML object) that breaks ``table``. ``label`` prefixes
    the entries (``[robust] ``); nested tables are named ``[name]`` (TOML) or, with
    ``json_style``, ``outer.name``."""
    try:
        _check(data, table, label, json_style)
    except InputError as error:
        raise InputError(f"{where}: {error}") from None


def _check(data, table: Table, label: str, json_style: bool = False) -> None:
    if table.each is not None:
        if not isinstance(data, dict):
            raise InputError(f"{label.rstrip('. ')} must hold tables, got {_show(data)}")
        for name, item in data.items():
            inner = f"{label.rstrip('. ')}.{name}" if json_style else f"[{label.strip(' []')}.{name}]"
            _check(item, table.each, f"{inner}." if json_style else f"{inner} ", json_style)
        return
    if not isinstance(data, dict):
        keys = table.keys()
        shown = ", ".join(keys[:6]) + (", ..." if len(keys) > 6 else "")
        raise InputError(f"{label.rstrip('. ') or 'the file'} must be a table (keys {shown}), got {_show(data)}")
    known = table.keys()
    for key in data:
        if key in known:
            continue
        near = difflib.get_close_matches(str(key), known, n=1, cutoff=0.8 if table.extra else 0.6)
        if table.extra and not near:
            continue
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise InputError(f"{label}key {str(key)!r} is unknown{hint} (keys: {', '.join(known)})")
    for field in table.fields:
        if field.name in data:
            field.check(data[field.name], f"{label}{field.name}")
        elif field.required:
            raise InputError(f"{label}{field.name} is missing ({field.describe()})")
    for sub in table.tables:
        if json_style:
            entry = f"{label.rstrip('. ')}.{sub.name}" if label.strip() else sub.name
        else:
            entry = f"[[{sub.name}]]" if sub.many else f"[{sub.name}]"
        if sub.name not in data:
            if sub.required:
                raise InputError(f"{entry} is missing")
            continue
        value = data[sub.name]
        if sub.many is None:
            _check(value, sub, f"{entry}." if json_style else f"{entry} ", json_style)
            continue
        least, most = sub.many
        if not isinstance(value, list) or not least <= len(value) <= most:
            count = len(value) if isinstance(value, list) else _show(value)
            raise InputError(f"{entry} must be {least} to {most} tables, got {count}")
        for i, item in enumerate(value, start=1):
            name = item.get("name", item.get("id")) if isinstance(item, dict) else None
            shown = f" ({name})" if isinstance(name, str) and IDENTIFIER.fullmatch(name) else ""
            _check(item, sub, f"{entry} {i}{shown} ", json_style)


def reference_rows(table: Table, json_style: bool = False) -> list[str]:
    """Markdown rows ``| key | type and range (basis: why) |`` of every field of
    ``table`` and its nested tables with a range, a list size or choices: the
    reference tables of docs/configuration.md are these rows."""
    rows = ["| key | type and range (basis: why) |", "| --- | --- |"]

    def walk(t: Table, prefix: str) -> None:
        if t.each is not None:
            walk(t.each, f"[{prefix.strip(' []')}.<name>] ")
        for field in t.fields:
            if field.bound is not None or field.many is not None or field.choices:
                rows.append(f"| `{prefix}{field.name}` | {field.describe()} |")
        for sub in t.tables:
            if json_style:
                walk(sub, f"{prefix}{sub.name}.")
            else:
                walk(sub, f"[[{sub.name}]] " if sub.many else f"[{sub.name}] ")

    walk(table, "")
    return rows


def near(name: str, allowed) -> str:
    """``; did you mean 'x'?`` for the valid name nearest ``name``, or ``""``."""
    return _near(name, allowed)


def _near(name: str, allowed) -> str:
    found = difflib.get_close_matches(str(name), [str(a) for a in allowed], n=1, cutoff=0.6)
    return f"; did you mean {found[0]!r}?" if found else ""


def _show(value) -> str:
    text = json.dumps(value) if isinstance(value, (bool, type(None), str)) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


# --- before parsing ------------------------------------------------------------------------


def regular_file(path: str | Path, what: str, max_bytes: int, hint: str = "") -> int:
    """The size [bytes] of the regular file at ``path``; :class:`InputError` if it is
    missing (with ``hint``), not a regular file (a folder, ``/dev/zero``, a pipe) or
    over ``max_bytes``."""
    try:
        status = os.stat(path)
    except FileNotFoundError:
        raise InputError(f"{what} {str(path)!r} not found" + (f"; {hint}" if hint else "")) from None
    except (OSError, ValueError) as error:
        raise InputError(f"cannot read {what} {str(path)!r}: {getattr(error, 'strerror', None) or error}") from None
    if not stat.S_ISREG(status.st_mode):
        kind = "a folder" if stat.S_ISDIR(status.st_mode) else "not a regular file (a device or a pipe?)"
        raise InputError(f"{what} {str(path)!r} is {kind}; give the path of a file")
    if status.st_size > max_bytes:
        raise InputError(
            f"{what} {str(path)!r} is {status.st_size / 2**20:.1f} MiB, over the {max_bytes / 2**20:g} MiB "
            "this reader takes; is it the right file?"
        )
    return status.st_size


def read_text(path: str | Path, what: str, max_bytes: int = MAX_TEXT_BYTES, hint: str = "") -> str:
    """The UTF-8 text of the regular file at ``path`` of at most ``max_bytes``."""
    regular_file(path, what, max_bytes, hint)
    try:
        with open(path, "rb") as handle:
            data = handle.read(max_bytes + 1)
    except OSError as error:
        raise InputError(f"cannot read {what} {str(path)!r}: {error.strerror}") from None
    if len(data) > max_bytes:  # grew since stat
        raise InputError(f"{what} {str(path)!r} is over the {max_bytes / 2**20:g} MiB this reader takes")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"cannot read {what} {str(path)!r}: not UTF-8 text") from None


_STRINGS = {
    "json": re.compile(r'"(?:[^"\\]|\\.)*"?', re.DOTALL),
    "toml": re.compile(r'"""[\s\S]*?(?:"""|$)|\'\'\'[\s\S]*?(?:\'\'\'|$)|"(?:[^"\\\n]|\\.)*"?|\'[^\'\n]*\'?|#[^\n]*'),
}
_BRACKETS = re.compile(r"[\[\]{}]")
_DIGITS = re.compile(r"[0-9_]{%d,}" % (MAX_DIGITS + 1))


def check_structure(text: str, what: str, syntax: str) -> None:
    """:class:`InputError` if ``text`` (``syntax`` ``"json"`` or ``"toml"``) nests
    brackets deeper than :data:`MAX_DEPTH` or holds a run of digits longer than
    :data:`MAX_DIGITS` outside its strings and comments."""
    bare = _STRINGS[syntax].sub('""', text)
    steps = (1 if c in "[{" else -1 for c in _BRACKETS.findall(bare))
    depth = max(itertools.accumulate(steps, initial=0))
    if depth > MAX_DEPTH:
        raise InputError(f"{what} nests {depth} levels deep, over the {MAX_DEPTH} any helmetopt file needs")
    if (run := _DIGITS.search(bare)) is not None:
        raise InputError(
            f"{what} holds a number of {len(run.group())}+ digits (at character {run.start()}), over the "
            f"{MAX_DIGITS} any value needs"
        )


def load_json(path: str | Path, what: str, max_bytes: int = MAX_TEXT_BYTES):
    """The parsed JSON of a bounded regular file, its structure checked first."""
    text = read_text(path, what, max_bytes)
    return parse_json(text, f"{what} {str(path)!r}")


def parse_json(text: str, what: str):
    check_structure(text, what, "json")
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as error:
        raise InputError(f"cannot read {what}: {error}".replace("\n", " ")) from None


def load_toml(path: str | Path, what: str, max_bytes: int = MAX_TEXT_BYTES, hint: str = "") -> dict:
    """The parsed TOML of a bounded regular file, its structure checked first."""
    text = read_text(path, what, max_bytes, hint)
    return parse_toml(text, f"{what} {str(path)!r}")


def parse_toml(text: str, what: str) -> dict:
    check_structure(text, what, "toml")
    try:
        return tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError, RecursionError) as error:
        raise InputError(f"{what} is not valid TOML: {error}".replace("\n", " ")) from None
