"""The commented TOML of a configuration (``tcallus config --show``) and the
parameter listing.

:func:`config_to_commented_toml` writes every key with its doc, unit, allowed
values and default (it parses back to the same Config); :func:`iter_params`
lists the parameters with their documentation.
"""
from __future__ import annotations

from dataclasses import fields
from typing import Any, Iterable, Iterator, NamedTuple

from .root import Config
from .schema import allowed_text, is_param, is_section, toml_value
from .tree import comment, key_table, walk

__all__ = ["ParamInfo", "iter_params", "config_to_commented_toml"]


class ParamInfo(NamedTuple):
    """One parameter, for listings (``tcallus config --show``)."""

    key: str
    value: Any
    default: Any
    kind: str
    doc: str
    unit: str | None
    allowed: str


def iter_params(config: Config | None = None) -> Iterator[ParamInfo]:
    """Every parameter of ``config`` (default: the defaults) with its documentation."""
    config = Config.default() if config is None else config
    defaults = key_table(type(config)).defaults
    for key, f, v in walk(config):
        m = f.metadata
        yield ParamInfo(key, v, defaults[key], m["kind"], m["doc"], m["unit"], allowed_text(m))


def config_to_commented_toml(config: Config | None = None,
                             header_lines: Iterable[str] = ()) -> str:
    """TOML of every key of ``config`` with a comment above each key: doc, unit,
    allowed values and default. It parses back (tomllib) to the same Config.
    """
    config = Config.default() if config is None else config
    out = [comment(line) for line in header_lines]
    if not out:
        out = ["# tcallus configuration: every key with its meaning, unit, allowed values and",
               "# default. A config file may set any subset; unknown keys are errors.",
               "# Override on the command line with --set section.key=value."]
    cfg_fields = {f.name: f for f in fields(config)}
    defaults = key_table(type(config)).defaults

    def emit_section(path: str, obj: Any, doc: str) -> None:
        params = [f for f in fields(obj) if is_param(f)]
        out.append("")
        out.append("# " + "=" * 78)
        out.append(comment(doc.replace("\n\n", " ").replace("\n", " ")))
        if params:
            out.append(f"[{path}]")
        for f in params:
            key = f"{path}.{f.name}"
            m = f.metadata
            v = getattr(obj, f.name)
            d = defaults[key]
            out.append("")
            out.append(comment(m["doc"]))
            info = []
            if m["unit"]:
                info.append(f"unit: {m['unit']}")
            info.append(f"allowed: {allowed_text(m)}")
            info.append(f"default: {toml_value(d)}" + ("" if v == d else " (changed)"))
            out.append(comment("; ".join(info)))
            out.append(f"{f.name} = {toml_value(v)}")
        for f in fields(obj):
            if is_section(f):
                emit_section(f"{path}.{f.name}", getattr(obj, f.name), f.metadata["doc"])

    for name, f in cfg_fields.items():
        emit_section(name, getattr(config, name), f.metadata["doc"])
    return "\n".join(out) + "\n"
