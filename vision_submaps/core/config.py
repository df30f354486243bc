"""Configuration as data: frozen dataclasses built from YAML/JSON mappings and ``section.key=value`` overrides.

Unknown keys are an error that names the key and lists the known ones; values are converted to the field's
type (so ``--set areas.ncut_max=0.25`` works from the command line). Nothing here holds global state.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import io
import textwrap
import tokenize
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from .errors import ConfigError, InputError

T = TypeVar("T")


def _convert(value: Any, annotation: Any, where: str) -> Any:
    origin = typing.get_origin(annotation)
    if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
        if isinstance(value, annotation):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping for section '{where}', got {value!r}")
        return from_dict(annotation, value, where)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
        for a in args:
            try:
                return _convert(value, a, where)
            except (ConfigError, ValueError, TypeError):
                continue
        raise ConfigError(f"{where}: cannot use {value!r} as {annotation}")
    if origin is typing.Literal:
        if value not in typing.get_args(annotation):
            raise ConfigError(f"{where}: {value!r} is not one of {typing.get_args(annotation)}")
        return value
    if origin in (tuple, list):
        if isinstance(value, str):
            value = yaml.safe_load(value)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        items: tuple[Any, ...] = typing.get_args(annotation)
        if origin is tuple and items and items[-1] is not Ellipsis:
            return tuple(_convert(v, a, where) for v, a in zip(value, items, strict=True))
        inner = items[0] if items else Any
        return origin(_convert(v, inner, where) for v in value)
    if annotation is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "yes", "1", "on", "false", "no", "0", "off"):
            return value.lower() in ("true", "yes", "1", "on")
        raise ConfigError(f"{where}: expected true/false, got {value!r}")
    if annotation is int:
        if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        try:
            return int(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: expected an integer, got {value!r}") from None
    if annotation is float:
        try:
            return float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: expected a number, got {value!r}") from None
    if annotation is str:
        return str(value)
    return value


#: The subsection of a stage's configuration that holds its experimental settings (see :func:`experimental_fields`).
EXPERIMENTAL = "experimental"


def experimental_fields(cls: type) -> frozenset[str]:
    """The settings of a configuration class that live under its ``experimental:`` subsection.

    A class lists them in ``EXPERIMENTAL_FIELDS``: switches of alternatives or ablations that no default uses,
    and numerical internals of a solver, kept configurable for experiments but not part of what a user tunes.
    In Python they are ordinary fields (``AreaConfig(max_depth=2)``); in YAML, in ``--set`` overrides and in
    ``run.json`` they are written ``areas.experimental.max_depth``.
    """
    return frozenset(getattr(cls, "EXPERIMENTAL_FIELDS", ()))


def _lift_experimental(cls: type, data: dict[str, Any], where: str) -> dict[str, Any]:
    """A section's mapping with its ``experimental`` subsection merged in (and checked)."""
    names = experimental_fields(cls)
    prefix = f"{where}." if where else ""
    direct = sorted(k for k in data if k in names)
    if direct:
        raise ConfigError(
            f"'{prefix}{direct[0]}' is an experimental setting: write it as '{prefix}{EXPERIMENTAL}.{direct[0]}'"
        )
    if EXPERIMENTAL not in data or not names:
        return data
    extra = data[EXPERIMENTAL]
    if not isinstance(extra, dict):
        raise ConfigError(f"{prefix}{EXPERIMENTAL}: expected a mapping, got {extra!r}")
    unknown = sorted(set(extra) - names)
    _raise_retired(cls, unknown, f"{prefix}{EXPERIMENTAL}.")
    if unknown:
        raise ConfigError(
            f"unknown configuration key '{prefix}{EXPERIMENTAL}.{unknown[0]}' (known there: {', '.join(sorted(names))})"
        )
    return {**{k: v for k, v in data.items() if k != EXPERIMENTAL}, **extra}


def _raise_retired(cls: type, keys: list[str], prefix: str) -> None:
    """A :class:`ConfigError` for the first of ``keys`` that the class lists in ``RENAMED_KEYS`` (naming where
    the setting is now) or in ``REMOVED_KEYS`` (saying why it went)."""
    renamed: dict[str, str] = getattr(cls, "RENAMED_KEYS", {})
    removed: dict[str, str] = getattr(cls, "REMOVED_KEYS", {})
    for key in keys:
        if key in renamed:
            raise ConfigError(f"configuration key '{prefix}{key}' has moved: it is now {renamed[key]}")
        if key in removed:
            raise ConfigError(f"configuration key '{prefix}{key}' was removed: {removed[key]}")


def from_dict(cls: type[T], data: dict[str, Any], where: str = "") -> T:
    """Build the dataclass ``cls`` from a mapping; unknown keys raise :class:`ConfigError` naming them."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls} is not a dataclass")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    data = _lift_experimental(cls, data, where)
    unknown = sorted(set(data) - set(fields))
    prefix = f"{where}." if where else ""
    _raise_retired(cls, unknown, prefix)
    if unknown:
        raise ConfigError(
            f"unknown configuration key '{prefix}{unknown[0]}' (known in {where or 'the top level'}: {', '.join(sorted(fields))})"
        )
    kwargs = {
        name: _convert(
            _with_field_default(fields[name], value), hints[name], f"{where}.{name}" if where else name
        )
        for name, value in data.items()
    }
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where or cls.__name__}: {exc}") from None


def _with_field_default(f: dataclasses.Field[Any], value: Any) -> Any:
    """A partial mapping for a nested section, completed from the field's own default (not the section class's
    defaults): ``StereoConfig.sparse_regions`` defaults to a ``RegionConfig`` with other values than
    ``RegionConfig()``, and overriding one key must keep the others."""
    if not isinstance(value, dict):
        return value
    if f.default_factory is not dataclasses.MISSING:
        base = f.default_factory()
    elif f.default is not dataclasses.MISSING:
        base = f.default
    else:
        return value
    if not (dataclasses.is_dataclass(base) and not isinstance(base, type)):
        return value
    return _deep_merge(to_dict(base), value)


def _deep_merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in update.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def to_dict(obj: Any) -> Any:
    """A dataclass (nested) as plain JSON/YAML-ready data, experimental settings in their subsection."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        names = experimental_fields(type(obj))
        out = {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.name not in names}
        extra = {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.name in names}
        return {**out, EXPERIMENTAL: extra} if extra else out
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``a.b.c=value`` strings (value parsed as YAML) to a nested mapping (a modified copy)."""
    out: dict[str, Any] = yaml.safe_load(yaml.safe_dump(data)) if data else {}
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override '{item}' is not of the form section.key=value")
        parts = key.strip().split(".")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override '{item}': '{p}' is not a section")
        node[parts[-1]] = yaml.safe_load(raw)
    return out


def load_config(cls: type[T], path: str | Path | None = None, overrides: list[str] | None = None) -> T:
    """The configuration ``cls`` from an optional YAML/JSON file plus overrides; defaults elsewhere."""
    data: dict[str, Any] = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise InputError(path, "configuration file not found")
        try:
            loaded = yaml.safe_load(path.read_text())
        except yaml.YAMLError as exc:
            raise InputError(path, f"not valid YAML/JSON ({exc})") from None
        if loaded is not None and not isinstance(loaded, dict):
            raise InputError(path, "configuration must be a mapping of sections")
        data = loaded or {}
    data = apply_overrides(data, overrides or [])
    try:
        return from_dict(cls, data)
    except ConfigError as exc:
        if path is not None:
            raise ConfigError(f"{path}: {exc}") from None
        raise


def field_comments(cls: type) -> dict[str, str]:
    """The comment written beside (or just above) each field of a dataclass in its source, by field name.

    These comments are the settings' documentation (unit and meaning, one line each); ``vision-submaps config
    --defaults`` prints them next to the values.
    """
    try:
        lines, _ = inspect.getsourcelines(cls)
    except (OSError, TypeError):
        return {}
    source = "".join(lines)
    comments: dict[int, str] = {}  # line (1-based, in the class source) -> comment text
    alone: set[int] = set()  # lines holding nothing but a comment
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT and not tok.string.startswith("#:"):
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
            if tok.line.strip().startswith("#"):
                alone.add(tok.start[0])
    tree = ast.parse(textwrap.dedent(source))
    out: dict[str, str] = {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    fields_ = [
        (n, n.target.id) for n in body if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)
    ]
    prev_end = 0
    for node, name in fields_:
        end = node.end_lineno or node.lineno
        beside = [comments[n] for n in range(node.lineno, end + 1) if n in comments and n not in alone]
        # A comment on the lines before the field documents it when nothing stands beside it; lines that
        # continue the previous field's comment (starting in lower case) are not among them.
        above = [comments[n] for n in range(prev_end + 1, node.lineno) if n in alone]
        while above and above[0][:1].islower():
            above.pop(0)
        follow = end + 1
        while beside and follow in alone and comments[follow][:1].islower():
            beside.append(comments[follow])
            follow += 1
        text = " ".join(beside or above)
        if text and "fmt:" not in text:
            out[name] = text
        prev_end = end
    return out


def _yaml_scalar(value: Any) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
    return text[: -len("...")].strip() if text.endswith("...") else text


def config_yaml(obj: Any, indent: int = 0) -> str:
    """A configuration (a dataclass instance) as YAML, each setting with the comment of its field.

    Nested dataclasses become sections; each section's experimental settings come last, in its
    ``experimental:`` subsection. Loading the text back with :func:`load_config` gives ``obj`` again;
    ``config_yaml(PipelineConfig())`` is what ``vision-submaps config --defaults`` prints.
    """
    comments = field_comments(type(obj))
    names = experimental_fields(type(obj))
    main = [f.name for f in dataclasses.fields(obj) if f.name not in names]
    extra = [f.name for f in dataclasses.fields(obj) if f.name in names]
    out = _yaml_lines(obj, main, comments, indent)
    if extra:
        out.append(
            "  " * indent + f"{EXPERIMENTAL}:  # alternatives and ablations no default uses, solver internals"
        )
        out += _yaml_lines(obj, extra, comments, indent + 1)
    return "\n".join(out)


def _yaml_lines(obj: Any, names: list[str], comments: dict[str, str], indent: int) -> list[str]:
    pad = "  " * indent
    out: list[str] = []
    for name in names:
        value = getattr(obj, name)
        note = f"  # {comments[name]}" if name in comments else ""
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            out += [f"{pad}{name}:{note}", config_yaml(value, indent + 1)]
        else:
            out.append(f"{pad}{name}: {_yaml_scalar(to_dict(value))}{note}")
    return out


def count_settings(obj: Any, experimental: bool | None = None) -> int:
    """Number of settings (leaf fields) of a configuration, nested sections included.

    Args:
        obj: the configuration (a dataclass instance).
        experimental: count only the experimental settings (True), only the others (False), or all (None).
    """
    names = experimental_fields(type(obj))
    total = 0
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            total += count_settings(value, experimental)
        elif experimental is None or experimental == (f.name in names):
            total += 1
    return total
