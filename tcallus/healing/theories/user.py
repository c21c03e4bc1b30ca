r"""A researcher's own regulation rule: ``regulation.theory = "python:..."``.

Three forms::

    python:package.module:function      an importable module
    python:/path/to/file.py:function    a Python file anywhere (a path ending in .py)
    entry:NAME                          an installed package's entry point NAME in the
                                        group "tcallus.regulation" (pyproject.toml:
                                        [project.entry-points."tcallus.regulation"])

The function is called once per day with the day's element stimuli, a
read-only mapping ``name -> numpy array`` (every array of the element grid's
shape; units in ``stimuli.units[name]``; names in
:data:`tcallus.healing.stimuli.UNITS`) and returns either

* an integer array of that shape holding one differentiated tissue code per
  element (:class:`~tcallus.healing.tissues.TissueCode`: FIBROUS = 1,
  CARTILAGE = 2, IMMATURE_BONE = 3, MATURE_BONE = 4, RESORPTION = 5), or
* a :class:`~tcallus.healing.theories.base.RuleResult` (codes plus named
  diagnostic fields written with the day's output).

Every element needs a code (those outside the callus are ignored). A function
may declare the stimuli it reads as an attribute ``fn.stimuli = ("eps_1",
...)``: a name the mechanics does not provide is then refused before day 0.

:func:`load_function` resolves a spec (the config calls it, so that a
missing file, module or function is a configuration error before any
computation); :class:`UserRule` wraps the function and checks every result
(shape, dtype, codes) with a message naming the function.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from tcallus.healing.stimuli import Stimuli

from .base import RuleOutputError, RuleResult, validate_codes

PREFIX = "python:"
ENTRY_PREFIX = "entry:"
#: the entry-point group of installed rules
ENTRY_GROUP = "tcallus.regulation"
FORMS = "python:MODULE:FUNCTION, python:/path/to/file.py:FUNCTION or entry:NAME"

_FILE_CACHE: dict[tuple[str, int], object] = {}


class RuleSpecError(ValueError):
    """A ``python:`` spec that cannot be resolved to a function."""


def is_user_spec(theory: str) -> bool:
    return isinstance(theory, str) and theory.startswith((PREFIX, ENTRY_PREFIX))


def _entry_point(name: str):
    from importlib.metadata import entry_points

    eps = entry_points(group=ENTRY_GROUP)
    found = [ep for ep in eps if ep.name == name]
    if not found:
        have = sorted({ep.name for ep in eps})
        raise RuleSpecError(f"no entry point {name!r} in the group {ENTRY_GROUP!r}"
                            + (f"; installed: {', '.join(have)}" if have else
                               " (no package installs one)"))
    ep = found[0]
    try:
        return ep.load(), ep.value
    except Exception as exc:  # noqa: BLE001 - the user's package
        raise RuleSpecError(f"loading entry point {name!r} ({ep.value}) raised "
                            f"{type(exc).__name__}: {exc}") from None


def parse_spec(spec: str) -> tuple[str, str, bool]:
    """``(target, function, is_file)`` of a ``python:`` spec (of ``entry:NAME``: the
    group, NAME, False)."""
    if isinstance(spec, str) and spec.startswith(ENTRY_PREFIX):
        name = spec[len(ENTRY_PREFIX):]
        if not name:
            raise RuleSpecError(f"{spec!r}: expected {FORMS}")
        return ENTRY_GROUP, name, False
    if not is_user_spec(spec):
        raise RuleSpecError(f"{spec!r} is not a user rule ({FORMS})")
    body = spec[len(PREFIX):]
    target, sep, func = body.rpartition(":")
    if not sep or not target or not func:
        raise RuleSpecError(f"{spec!r}: expected {FORMS}")
    if not func.isidentifier():
        raise RuleSpecError(f"{spec!r}: {func!r} is not a Python function name")
    is_file = target.endswith(".py") or os.sep in target or "/" in target
    return target, func, is_file


def _load_file(path: Path):
    p = path.expanduser().resolve()
    if not p.is_file():
        raise RuleSpecError(f"no such file {str(path)!r}")
    key = (str(p), p.stat().st_mtime_ns)
    mod = _FILE_CACHE.get(key)
    if mod is None:
        name = "tcallus_user_rule_" + hashlib.sha1(str(p).encode()).hexdigest()[:12]
        spec = importlib.util.spec_from_file_location(name, p)
        if spec is None or spec.loader is None:
            raise RuleSpecError(f"cannot load {str(p)!r} as a Python file")
        mod = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(mod)
        except Exception as exc:  # noqa: BLE001 - the user's code: report, don't crash
            raise RuleSpecError(f"loading {str(p)!r} raised {type(exc).__name__}: {exc}") from None
        _FILE_CACHE[key] = mod
    return mod


def _load_module(name: str):
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name and (name == exc.name or name.startswith(exc.name + ".")):
            raise RuleSpecError(f"no module named {name!r} (is it on the Python path? "
                                "a file needs a path ending in .py)") from None
        raise RuleSpecError(f"importing {name!r} raised ModuleNotFoundError: {exc}") from None
    except Exception as exc:  # noqa: BLE001
        raise RuleSpecError(f"importing {name!r} raised {type(exc).__name__}: {exc}") from None


def load_function(spec: str) -> Callable:
    """The function a ``python:`` or ``entry:`` spec names; :class:`RuleSpecError` naming
    what is missing."""
    target, func, is_file = parse_spec(spec)
    if spec.startswith(ENTRY_PREFIX):
        fn, value = _entry_point(func)
        if not callable(fn):
            raise RuleSpecError(f"entry point {func!r} ({value}) is not callable")
        return fn
    mod = _load_file(Path(target)) if is_file else _load_module(target)
    fn = getattr(mod, func, None)
    where = f"file {target!r}" if is_file else f"module {target!r}"
    if fn is None:
        public = sorted(k for k, v in vars(mod).items() if callable(v) and not k.startswith("_"))
        raise RuleSpecError(f"{where} has no function {func!r}"
                            + (f"; it defines {', '.join(public[:10])}" if public else ""))
    if not callable(fn):
        raise RuleSpecError(f"{func!r} in {where} is not callable")
    st = getattr(fn, "stimuli", ())
    if isinstance(st, str) or not all(isinstance(s, str) for s in st):
        raise RuleSpecError(f"{func!r} in {where}: its 'stimuli' attribute must be a tuple "
                            "of stimulus names")
    return fn


def source_sha256(spec: str) -> str | None:
    """sha256 of the rule's source file (None where it has none)."""
    target, _, is_file = parse_spec(spec)
    if spec.startswith(ENTRY_PREFIX):
        return None
    if is_file:
        path = Path(target).expanduser().resolve()
    else:
        path = getattr(sys.modules.get(target), "__file__", None)
        if path is None:
            return None
        path = Path(path)
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _read_only(stimuli: Mapping[str, np.ndarray]):
    """The stimuli as read-only views (a user function cannot change the day's fields)."""
    views = {}
    for k, v in stimuli.items():
        a = np.asarray(v).view()
        a.flags.writeable = False
        views[k] = a
    units = getattr(stimuli, "units", None)
    return Stimuli(views, units) if units is not None else views


class UserRule:
    """A user function as a :class:`~tcallus.healing.theories.base.RegulationRule`
    (module docstring). ``name`` is the spec; messages name the function."""

    #: a rule from outside the package: any exception it raises stops the run
    #: as a failed run naming it, not as an internal error
    external = True

    def __init__(self, spec: str, fn: Callable | None = None):
        self.name = spec
        self.fn = load_function(spec) if fn is None else fn
        self.stimuli = tuple(getattr(self.fn, "stimuli", ()))
        target, func, is_file = parse_spec(spec)
        if spec.startswith(ENTRY_PREFIX):
            self._who = f"entry point {func!r} of {target!r}"
        else:
            self._who = f"function {func!r} of {'file' if is_file else 'module'} {target!r}"

    def regulate(self, stimuli: Mapping[str, np.ndarray]) -> RuleResult:
        shape = next(iter(stimuli.values())).shape if len(stimuli) else ()
        try:
            out = self.fn(_read_only(stimuli))
        except Exception as exc:  # noqa: BLE001 - the user's code
            raise RuleOutputError(f"{self._who} raised {type(exc).__name__}: {exc}") from exc
        if isinstance(out, RuleResult):
            codes, extra = out.codes, dict(out.fields)
        else:
            codes, extra = out, {}
        if codes is None:
            raise RuleOutputError(f"{self._who} returned None; expected an integer array of "
                                  f"tissue codes of shape {shape}")
        codes = validate_codes(codes, shape, self._who)
        for k, v in extra.items():
            if np.shape(v) != shape:
                raise RuleOutputError(f"{self._who} returned field {k!r} of shape {np.shape(v)}; "
                                      f"expected {shape}")
        return RuleResult(codes=codes, fields=extra)

    def parameters_used(self) -> dict:
        return {"theory": self.name, "function": self._who, "source_sha256": source_sha256(self.name)}
