"""The schema machinery of the configuration: how a parameter is declared and checked.

A physics module declares its section as a frozen dataclass of :func:`param`
fields (default, doc string, unit and allowed range or values in the field's
``metadata`` and nowhere else), deriving from :class:`Section`, and registers
it with :func:`tcallus.config.registry.register_section`. This module imports
nothing of the physics, so any module may import it.

Each value is type-checked (ints are accepted for floats, bools never for
numbers) and range-checked on construction (:meth:`Section.__post_init__`),
so an invalid section cannot exist. Errors are :class:`ConfigError` (an
:class:`~tcallus.errors.InputError`) naming the key, the given value, the
allowed range or values and the unit, e.g.::

    regulation.prendergast.a = -1: must be > 0 (octahedral shear strain, dimensionless)
"""
from __future__ import annotations

import dataclasses
import difflib
import inspect
import math
import numbers
from dataclasses import field, fields
from typing import Any, Iterable, Mapping

import tomli_w

from tcallus.errors import InputError

__all__ = ["ConfigError", "param", "subsection", "Section", "section_doc", "check_order", "is_param",
           "is_section", "show", "allowed_text", "suggest", "coerce", "toml_value"]


class ConfigError(InputError):
    """Invalid configuration: message names the key, the value and what is allowed."""


# ---------------------------------------------------------------------------
# parameter declaration
# ---------------------------------------------------------------------------
_KINDS = ("bool", "int", "float", "str", "list[int]", "list[float]", "list[str]")


def _infer_kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    raise TypeError(f"param: cannot infer the kind of {value!r}; pass kind=")


def param(default: Any, doc: str, unit: str | None = None, *, min: float | None = None,
          max: float | None = None, min_exclusive: bool = False, max_exclusive: bool = False,
          choices: Iterable[str] | None = None, kind: str | None = None,
          unique: bool = True, examples: Iterable[str] | None = None):
    """Declare one configuration parameter as a dataclass field.

    ``default`` : the default value (a list/tuple for list kinds; stored as a tuple).
    ``doc`` : what the parameter means (one or two sentences).
    ``unit`` : free text shown in messages and comments, e.g. ``"mm"`` or
    ``"stimulus S, dimensionless"``; None for bools and choice strings.
    ``min``, ``max`` (+ ``*_exclusive``) : numeric range (of each item for lists).
    ``choices`` : allowed strings (of each item for ``list[str]``).
    ``kind`` : one of ``bool, int, float, str, list[int], list[float], list[str]``;
    inferred from ``default`` if omitted (for lists from the first item).
    ``unique`` : list items must not repeat.
    ``examples`` : for an open-ended string (no ``choices``), valid values a test
    or a document may draw from (e.g. the built-in theories; a user's
    ``python:`` rule is valid too).
    """
    if isinstance(default, (list, tuple)):
        default = tuple(default)
        if kind is None:
            if not default:
                raise TypeError("param: empty list default needs kind=")
            kind = f"list[{_infer_kind(default[0])}]"
    elif kind is None:
        kind = _infer_kind(default)
    if kind not in _KINDS:
        raise TypeError(f"param: unknown kind {kind!r}")
    meta = {
        "doc": doc, "unit": unit, "kind": kind, "min": min, "max": max,
        "min_exclusive": min_exclusive, "max_exclusive": max_exclusive,
        "choices": tuple(choices) if choices is not None else None, "unique": unique,
        "examples": tuple(examples) if examples is not None else None,
    }
    return field(default=default, metadata=meta)


def subsection(cls: type, doc: str, factory=None):
    """A field holding a nested section dataclass (``Config.model``, ``tissues.cartilage``)."""
    return field(default_factory=cls if factory is None else factory,
                 metadata={"section": cls, "doc": doc})


def _is_param(f: dataclasses.Field) -> bool:
    return "kind" in f.metadata


def _is_section(f: dataclasses.Field) -> bool:
    return bool(f.metadata.get("section"))


# ---------------------------------------------------------------------------
# formatting
# ---------------------------------------------------------------------------
def _num(x: float) -> str:
    return f"{x:.12g}"


def _show(v: Any) -> str:
    """A value as it appears in messages: strings quoted, TOML booleans."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, float):
        return repr(float(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_show(x) for x in v) + "]"
    return str(v)


def _toml_value(v: Any) -> str:
    """A value as TOML source text."""
    if isinstance(v, tuple):
        v = list(v)
    return tomli_w.dumps({"v": v})[len("v = "):].strip()


def _range_text(meta: Mapping[str, Any]) -> str:
    lo, hi = meta["min"], meta["max"]
    if lo is not None and hi is not None:
        a = "(" if meta["min_exclusive"] else "["
        b = ")" if meta["max_exclusive"] else "]"
        return f"in {a}{_num(lo)}, {_num(hi)}{b}"
    if lo is not None:
        return f"{'>' if meta['min_exclusive'] else '>='} {_num(lo)}"
    if hi is not None:
        return f"{'<' if meta['max_exclusive'] else '<='} {_num(hi)}"
    return ""


def _item_text(meta: Mapping[str, Any]) -> str:
    """Allowed values of a scalar (or of each list item), e.g. ``integer in [0, 5]``."""
    kind = meta["kind"]
    item = kind[5:-1] if kind.startswith("list[") else kind
    names = {"int": "integer", "float": "number", "bool": "true or false", "str": "string"}
    if meta["choices"] is not None:
        return "one of " + ", ".join(meta["choices"])
    if meta.get("examples"):
        return "string: " + ", ".join(meta["examples"]) + " or another form described above"
    rng = _range_text(meta)
    return names[item] + (" " + rng if rng else "")


def _allowed_text(meta: Mapping[str, Any]) -> str:
    """Human description of the allowed values, e.g. ``integer in [0, 5]``."""
    if meta["kind"].startswith("list["):
        return f"list of {'distinct ' if meta['unique'] else ''}items, each {_item_text(meta)}"
    return _item_text(meta)


def _suggest(word: str, candidates: Iterable[str], cutoff: float = 0.6) -> str:
    m = difflib.get_close_matches(word, list(candidates), n=1, cutoff=cutoff)
    return f" (did you mean {m[0]!r}?)" if m else ""


def _fail(key: str, given: Any, problem: str, meta: Mapping[str, Any],
          hint: str = "") -> ConfigError:
    unit = meta.get("unit")
    tail = f" ({unit})" if unit else ""
    return ConfigError(f"{key} = {_show(given)}: {problem}{tail}{hint}")


# ---------------------------------------------------------------------------
# value checking
# ---------------------------------------------------------------------------
def _check_scalar(key: str, given: Any, v: Any, kind: str, meta: Mapping[str, Any],
                  what: str = "") -> Any:
    """Type- and range-check one scalar; return it as a builtin of ``kind``.

    ``given`` is what the message shows (the whole list for list items);
    ``what`` prefixes the problem (``"item 'x': "``).
    """
    if kind in ("int", "float"):
        need = "an integer" if kind == "int" else "a number"
        if isinstance(v, bool):
            raise _fail(key, given, f"{what}must be {need}, not a boolean", meta)
        if not isinstance(v, numbers.Real):
            raise _fail(key, given, f"{what}must be {need}", meta)
        if kind == "int":
            if not isinstance(v, numbers.Integral):
                raise _fail(key, given, f"{what}must be an integer", meta)
            v = int(v)
        else:
            v = float(v)
            if not math.isfinite(v):
                raise _fail(key, given, f"{what}must be a finite number", meta)
        lo, hi = meta["min"], meta["max"]
        bad = (lo is not None and (v <= lo if meta["min_exclusive"] else v < lo)) or \
              (hi is not None and (v >= hi if meta["max_exclusive"] else v > hi))
        if bad:
            raise _fail(key, given, f"{what}must be {_range_text(meta)}", meta)
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise _fail(key, given, f"{what}must be true or false", meta)
        return v
    # str
    if not isinstance(v, str):
        raise _fail(key, given, f"{what}must be a string", meta)
    choices = meta["choices"]
    if choices is not None and v not in choices:
        raise _fail(key, given, f"{what}not one of {', '.join(choices)}", meta,
                    _suggest(v, choices))
    return v


def _coerce(key: str, value: Any, meta: Mapping[str, Any]) -> Any:
    """Validate ``value`` for the parameter ``key``; return its canonical form.

    Canonical forms: builtin ``bool/int/float/str``; lists become tuples.
    """
    kind = meta["kind"]
    if not kind.startswith("list["):
        return _check_scalar(key, value, value, kind, meta)
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise _fail(key, value, f"must be a list, each item {_item_text(meta)}", meta)
    item_kind = kind[5:-1]
    out = []
    for x in value:
        out.append(_check_scalar(key, value, x, item_kind, meta, what=f"item {_show(x)}: "))
    if meta["unique"]:
        seen = set()
        for x in out:
            if x in seen:
                raise _fail(key, value, f"item {_show(x)} repeated", meta)
            seen.add(x)
    return tuple(out)


class Section:
    """Mixin of every section dataclass: validates (and canonicalises) on construction.

    ``_prefix`` is the section's key prefix in messages (its path, e.g.
    ``"regulation.carter"``, given again to
    :func:`~tcallus.config.registry.register_section`). Subclasses may define
    ``_cross_check()`` for checks between their own fields.
    """

    _prefix = ""

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if _is_param(f):
                object.__setattr__(self, f.name, _coerce(f"{self._prefix}.{f.name}", v, f.metadata))
            elif _is_section(f):
                expected = f.metadata["section"]
                if not isinstance(v, expected):
                    raise ConfigError(f"{self._prefix}.{f.name}: expected a {expected.__name__}, "
                                      f"got {type(v).__name__}")
        self._cross_check()

    def _cross_check(self) -> None:
        pass


def check_order(section: Any, names: tuple[str, ...], *, decreasing: bool, what: str,
                unit: str) -> None:
    """Raise :class:`ConfigError` unless the fields ``names`` of ``section``
    strictly decrease (or increase); the message names the first key out of
    order, the one before it, the order and ``unit``."""
    p = section._prefix
    rel, word = (" > ", "decrease") if decreasing else (" < ", "increase")
    for first, second in zip(names[:-1], names[1:]):
        a, b = getattr(section, first), getattr(section, second)
        if not (b < a if decreasing else a < b):
            raise ConfigError(f"{p}.{second} = {_show(b)}: must be {'<' if decreasing else '>'} "
                              f"{p}.{first} = "
                              f"{_show(a)} ({what} must {word}: {rel.join(names)}; {unit})")


def section_doc(cls: type) -> str:
    return inspect.getdoc(cls) or ""


#: the public names of the helpers the package's other modules use
is_param, is_section, show, allowed_text = _is_param, _is_section, _show, _allowed_text
suggest, coerce, toml_value = _suggest, _coerce, _toml_value
