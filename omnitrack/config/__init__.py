"""Configuration: one YAML file, one section per stage, strict validation.

Each stage's section is a frozen dataclass in its own module of this package (``config/synth.py``,
``config/detect.py``, …), defining module-level ``SECTION`` (the YAML key) and ``Section`` (the dataclass). Those
field defaults are the only home of defaults in omnitrack; every field carries a comment, which
:func:`default_yaml` copies into ``configs/default.yaml``.

A user's YAML holds overrides only. Unknown sections/keys and wrong types are :class:`ConfigError` (exit 2) naming
the key, the value and a "did you mean" hint.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import inspect
import io
import math
import tokenize
import types
import typing
from pathlib import Path
from typing import Any, Mapping

import yaml

from ..errors import ConfigError

# Section modules, in pipeline order. Each defines SECTION and Section.
SECTION_MODULES = ("synth", "calibrate", "features", "svm", "detect", "track", "evaluate")


def _modules():
    return [importlib.import_module(f"{__name__}.{m}") for m in SECTION_MODULES]


def section_classes() -> dict[str, type]:
    """``{yaml_key: dataclass}`` for every stage section, in pipeline order."""
    return {mod.SECTION: mod.Section for mod in _modules()}


class Config:
    """All sections, as attributes named by their YAML key (``cfg.detect``, ``cfg.extract_features``, …)."""

    __slots__ = ("_sections",)

    def __init__(self, sections: Mapping[str, Any]):
        object.__setattr__(self, "_sections", dict(sections))

    def __getattr__(self, name: str) -> Any:
        try:
            return self._sections[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name, value):
        raise AttributeError("Config is immutable; use Config.replace(section, **changes)")

    def __getitem__(self, name: str) -> Any:
        return self._sections[name]

    def __eq__(self, other) -> bool:
        return isinstance(other, Config) and self.to_dict() == other.to_dict()

    def replace(self, section: str, **changes: Any) -> "Config":
        """A copy with fields of one section changed (validated like YAML input)."""
        cls = type(self._sections[section])
        current = dataclasses.asdict(self._sections[section])
        current.update(changes)
        new = dict(self._sections)
        new[section] = _build(cls, section, current)
        return Config(new)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {k: _plain(dataclasses.asdict(v)) for k, v in self._sections.items()}

    def section_dict(self, name: str) -> dict[str, Any]:
        return _plain(dataclasses.asdict(self._sections[name]))

    def digest(self, name: str) -> str:
        from ..workspace import digest_obj

        return digest_obj(self.section_dict(name))


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


# --------------------------------------------------------------------------------------------------------------
# Type checking of YAML values against dataclass annotations
# --------------------------------------------------------------------------------------------------------------
def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {_type_name(args[0])}"
        return "list [" + ", ".join(_type_name(a) for a in args) + "]"
    if tp is type(None):
        return "null"
    return getattr(tp, "__name__", str(tp))


class _Mismatch(Exception):
    pass


def _coerce(value: Any, tp: Any) -> Any:
    """Return ``value`` converted to ``tp`` or raise _Mismatch. Lists become tuples; ints are accepted as floats."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is typing.Literal:
        if value in typing.get_args(tp):
            return value
        raise _Mismatch
    if origin in (typing.Union, types.UnionType):
        for a in typing.get_args(tp):
            try:
                return _coerce(value, a)
            except _Mismatch:
                continue
        raise _Mismatch
    if tp is type(None):
        if value is None:
            return None
        raise _Mismatch
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise _Mismatch
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0]) for v in value)
        if len(args) != len(value):
            raise _Mismatch
        return tuple(_coerce(v, a) for v, a in zip(value, args))
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise _Mismatch
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _Mismatch
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            v = float(value)
            if math.isnan(v):
                raise _Mismatch
            return v
        raise _Mismatch
    if tp is str:
        if isinstance(value, str):
            return value
        raise _Mismatch
    if isinstance(value, tp):
        return value
    raise _Mismatch


def _hint(name: str, choices) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    if close:
        return f"; did you mean '{close[0]}'?"
    return "; known: " + ", ".join(sorted(choices))


def _build(cls: type, section: str, values: Mapping[str, Any]) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in values.items():
        if key not in fields:
            raise ConfigError(f"unknown config key '{section}.{key}'{_hint(str(key), fields)}")
        try:
            kwargs[key] = _coerce(value, hints[key])
        except _Mismatch:
            raise ConfigError(f"config key '{section}.{key}': expected {_type_name(hints[key])}, "
                              f"got {value!r} ({type(value).__name__})") from None
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        msg = str(exc)
        if not msg.startswith(("config key", "unknown config key")):
            msg = f"config section '{section}': {msg}"
        raise ConfigError(msg) from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"config section '{section}': {exc}") from None


def defaults() -> Config:
    return Config({name: cls() for name, cls in section_classes().items()})


def from_mapping(data: Mapping[str, Any] | None, source: str = "config") -> Config:
    """Defaults merged with a mapping of ``{section: {key: value}}`` overrides, strictly validated."""
    classes = section_classes()
    data = dict(data or {})
    data.pop("format", None)
    data.pop("version", None)
    sections = {}
    for name in data:
        if name not in classes:
            raise ConfigError(f"{source}: unknown config section '{name}'{_hint(str(name), classes)}")
    for name, cls in classes.items():
        over = data.get(name) or {}
        if not isinstance(over, Mapping):
            raise ConfigError(f"{source}: section '{name}' must be a mapping of keys to values, got {over!r}")
        sections[name] = _build(cls, name, over)
    return Config(sections)


def load(path: str | Path | None) -> Config:
    """Defaults, overridden by the YAML at ``path`` when it exists (``None`` → defaults only)."""
    if path is None:
        return defaults()
    path = Path(path)
    if not path.exists():
        return defaults()
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({str(exc).splitlines()[0]}); fix the syntax") from None
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping of sections, got {type(data).__name__}")
    try:
        return from_mapping(data, source=str(path))
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None


# --------------------------------------------------------------------------------------------------------------
# default.yaml generation (with the field comments)
# --------------------------------------------------------------------------------------------------------------
def _field_comments(cls: type) -> dict[str, str]:
    """Comments of each field in the dataclass source: the trailing ``# …`` or the comment lines just above."""
    try:
        src = inspect.getsource(cls)
    except (OSError, TypeError):
        return {}
    comments: dict[str, str] = {}
    pending: list[str] = []
    names = {f.name for f in dataclasses.fields(cls)}
    lines = src.splitlines()
    toks = list(tokenize.generate_tokens(io.StringIO(src).readline))
    trailing = {t.start[0]: t.string.lstrip("#").strip() for t in toks if t.type == tokenize.COMMENT}
    for i, line in enumerate(lines, start=1):
        s = line.strip()
        if s.startswith("#"):
            pending.append(s.lstrip("#").strip())
            continue
        head = s.split(":", 1)[0].strip()
        if ":" in s and head in names and head not in comments:
            text = trailing.get(i) if not s.startswith("#") and i in trailing else None
            comments[head] = text or " ".join(pending)
        pending = [] if s else pending
    return comments


def default_yaml() -> str:
    out = ["# omnitrack default configuration — GENERATED from omnitrack/config/*.py by `make config`; do not edit.",
           "# Copy the keys you want to change into <workspace>/config.yaml (overrides only).", ""]
    for name, cls in section_classes().items():
        doc = (inspect.getdoc(cls) or "").splitlines()
        if doc and doc[0].startswith(cls.__name__ + "("):  # dataclass's generated signature, not a real docstring
            doc = []
        out.append(f"{name}:" + (f"  # {doc[0]}" if doc else ""))
        comments = _field_comments(cls)
        inst = cls()
        for f in dataclasses.fields(cls):
            value = _plain(getattr(inst, f.name))
            rendered = yaml.safe_dump({f.name: value}, default_flow_style=True, width=1000).strip()
            rendered = rendered[1:-1] if rendered.startswith("{") else rendered
            c = comments.get(f.name, "")
            out.append(f"  {rendered}" + (f"  # {c}" if c else ""))
        out.append("")
    return "\n".join(out)


def write_resolved(cfg: Config, path: str | Path) -> None:
    from ..workspace import dumps_yaml, atomic_write_text

    text = "# defaults + overrides as last used (written by omnitrack)\n" + dumps_yaml(cfg.to_dict())
    atomic_write_text(path, text)


__all__ = ["Config", "defaults", "from_mapping", "load", "default_yaml", "section_classes", "write_resolved",
           "SECTION_MODULES"]
