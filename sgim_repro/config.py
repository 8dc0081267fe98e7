"""Frozen, documented, hashable configs.

Every value the paper does not fix is a field of a frozen dataclass, declared with :func:`option`, which
records its documentation and its provenance tag:

* ``paper``: stated in the paper (Nguyen & Oudeyer 2012);
* ``lineage``: standard in the SAGG-RIAC / SGIM family;
* ``ours``: a choice of this project.

Configs serialise to plain dicts (JSON / TOML), are validated when built (a bad value raises
:class:`ConfigError` naming the field and what was expected) and are hashed (sha256 of canonical JSON)
to name the data they produce. Each field's value is converted to its type hint by :func:`msgspec.convert`
(strict: a list becomes a tuple, an int a float, nothing else changes type), whether the config is built
in Python, from a mapping (:func:`from_dict`: a TOML file, a record, a job) or by ``--set``.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import typing
from collections.abc import Callable, Mapping
from typing import Any, Literal, get_args, get_origin

import msgspec

TAGS = ("paper", "lineage", "ours")

#: The largest movement budget a run accepts (``RunConfig.movements``): 100 times the default 10,000, some
#: tens of minutes of a run on one core and an archive of about 170 MB; beyond it is a typo (docs/reliability.md).
MAX_MOVEMENTS = 1_000_000


class ConfigError(ValueError):
    """A config field has a value of the wrong type or range, or is unknown."""


def option(
    default: Any,
    doc: str,
    tag: Literal["paper", "lineage", "ours"],
    *,
    check: Callable[[Any], bool] | None = None,
    expect: str = "",
    sparse: bool = False,
) -> Any:
    """Declare a config field.

    Args:
        default: the default value (immutable: a number, string, bool or tuple).
        doc: one or two sentences with units; becomes ``--help`` and docs text.
        tag: provenance, one of ``paper``, ``lineage``, ``ours``.
        check: optional predicate on the (type-checked) value.
        expect: what ``check`` requires, in words, for the error message.
        sparse: the field is left out of :func:`to_dict` (so of the config's hash and of the record) while
            it holds its default. A field added after runs were archived is declared sparse so that adding
            it changes no existing run's config hash or bytes; reading a dict without it gives the default.
    """
    if tag not in TAGS:
        raise ValueError(f"tag must be one of {TAGS}, got {tag!r}")
    return dataclasses.field(
        default=default, metadata={"doc": doc, "tag": tag, "check": check, "expect": expect, "sparse": sparse}
    )


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _freeze(value: Any) -> Any:
    """Lists (at any depth) as tuples, so a free-form value stays hashable."""
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    return value


def _finite(value: Any) -> bool:
    """No NaN or infinity, at any depth (msgspec takes them as floats; canonical JSON cannot hold them)."""
    if isinstance(value, tuple):
        return all(_finite(v) for v in value)
    return not isinstance(value, float) or math.isfinite(value)


def _type_name(tp: Any) -> str:
    if get_origin(tp) is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _field_value(cls: type, name: str, value: Any, tp: Any) -> Any:
    """``value`` as field ``name`` of ``cls`` holds it, converted by msgspec (strict: lists become tuples and
    ints floats, nothing else changes type); a TOML table becomes (key, value) pairs, a mapping a nested
    config. Raises :class:`ConfigError` naming the field, the value and the type expected."""
    if dataclasses.is_dataclass(tp) and isinstance(value, Mapping):
        return from_dict(tp, value)
    ok = True
    if get_origin(tp) is tuple:
        if isinstance(value, Mapping):
            value = tuple(sorted(value.items()))  # a TOML table for a tuple of (key, value) pairs
        elif isinstance(value, list):
            value = tuple(value)
        ok = isinstance(value, tuple)  # not a set (msgspec would take one, in no fixed order)
    try:
        out = _freeze(msgspec.convert(value, tp, strict=True)) if ok else None  # _freeze: lists in an Any
        ok = ok and _finite(out)
    except msgspec.ValidationError:
        ok = False
    if not ok:
        raise ConfigError(f"{cls.__name__}.{name} = {value!r}: expected {_type_name(tp)}")
    return out


class Config:
    """Mixin for frozen config dataclasses: conversion and validation on construction.

    Every field's value is converted to its declared type (see :func:`_field_value`) and checked by its
    ``check=`` predicate; the first bad field raises :class:`ConfigError`.
    """

    def __post_init__(self) -> None:
        cls = type(self)
        hints = _hints(cls)
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = _field_value(cls, f.name, getattr(self, f.name), hints[f.name])
            object.__setattr__(self, f.name, value)
            check = f.metadata.get("check")
            if check is not None and not check(value):
                expect = f.metadata.get("expect") or "a valid value"
                raise ConfigError(f"{cls.__name__}.{f.name} = {value!r}: expected {expect}")


def to_dict(cfg: Any) -> dict[str, Any]:
    """A config as a plain dict of JSON-able values (tuples become lists, nested configs dicts).

    A ``sparse`` field (see :func:`option`) at its default is left out.
    """

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {
                f.name: conv(getattr(v, f.name))
                for f in dataclasses.fields(v)
                if not (f.metadata.get("sparse") and getattr(v, f.name) == f.default)
            }
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        return v

    return conv(cfg)


def from_dict(cls: type, data: Mapping[str, Any], source: str = "") -> Any:
    """Build a config of class ``cls`` from a mapping (JSON, a TOML file, an archive's record, a job).

    Nested configs come from nested mappings (TOML tables); every value is converted and checked as the
    constructor does. Errors name the field and, given, the ``source``; an unknown key is refused with the
    known ones.

    Raises:
        ConfigError: an unknown key, a value of the wrong type or range, ``data`` not a mapping.
    """
    where = f" in {source}" if source else ""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{cls.__name__}{where}: expected a table of fields, got {data!r}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(
            f"unknown field(s) {', '.join(unknown)}{where} for {cls.__name__}; known: {', '.join(sorted(names))}"
        )
    hints = _hints(cls)
    kwargs = {
        k: from_dict(hints[k], v, source) if dataclasses.is_dataclass(hints[k]) and isinstance(v, Mapping) else v
        for k, v in data.items()
    }
    try:
        return cls(**kwargs)
    except ConfigError as exc:  # a nested config's error comes from its own from_dict, already with source
        raise ConfigError(f"{exc} (in {source})" if source else str(exc)) from None


#: The former name of :func:`from_dict` (it was the TOML reader's copy), kept for archive/verify.py.
from_nested = from_dict


def canonical_json(obj: Any) -> str:
    """Deterministic JSON: sorted keys, no spaces, floats as shortest round-trip repr."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def config_hash(cfg: Any, length: int = 16) -> str:
    """sha256 of the canonical JSON of a config (or of a dict of configs), truncated to ``length`` hex digits."""
    data = to_dict(cfg) if dataclasses.is_dataclass(cfg) else cfg
    return hashlib.sha256(canonical_json(data).encode()).hexdigest()[:length]


def describe(cls: type) -> list[dict[str, Any]]:
    """One row per field: name, type, default, tag and doc (for docs pages and ``--help``)."""
    hints = _hints(cls)
    rows = []
    for f in dataclasses.fields(cls):
        rows.append(
            {
                "name": f.name,
                "type": _type_name(hints[f.name]),
                "default": f.default,
                "tag": f.metadata.get("tag", ""),
                "doc": f.metadata.get("doc", ""),
            }
        )
    return rows


# Small predicates used by configs' ``check=``.
def positive(v: Any) -> bool:
    """All numbers > 0 (a number or a tuple of numbers)."""
    return all(x > 0 for x in v) if isinstance(v, tuple) else v > 0


# ----- files and overrides ----------------------------------------------------------------------------
@functools.cache
def _nested_fields(cls: type, prefix: str = "") -> dict[str, tuple[str, ...]]:
    """Map every (dotted) field path of a config class to its path tuple (cached: do not change it)."""
    out: dict[str, tuple[str, ...]] = {}
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        path = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(tp):
            out.update(_nested_fields(tp, path + "."))
        else:
            out[path] = tuple(path.split("."))
    return out


def parse_value(text: str) -> Any:
    """A ``--set`` value: TOML syntax (``3``, ``0.5``, ``true``, ``[1, 2]``, ``"x"``), else the bare string."""
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(cfg: Any, overrides: list[str]) -> Any:
    """Apply ``field=value`` overrides (dotted paths like ``learner.window``, or a bare unique field name).

    Raises:
        ConfigError: malformed override, unknown or ambiguous field, or a bad value.
    """
    changes = []
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set expects field=value, got {item!r}")
        name, text = (s.strip() for s in item.split("=", 1))
        changes.append((field_path(cfg, name), parse_value(text)))
    return _set_paths(cfg, changes)


def _set_paths(cfg: Any, changes: list[tuple[tuple[str, ...], Any]]) -> Any:
    """Set several fields at once, so a constraint across fields (p1 + p2 + p3 = 1) sees them together."""
    direct: dict[str, Any] = {}
    nested: dict[str, list[tuple[tuple[str, ...], Any]]] = {}
    for path, value in changes:
        if len(path) == 1:
            direct[path[0]] = value  # converted and checked by the config's __post_init__
        else:
            nested.setdefault(path[0], []).append((path[1:], value))
    for name, sub in nested.items():
        direct[name] = _set_paths(getattr(cfg, name), sub)
    try:
        return dataclasses.replace(cfg, **direct)
    except TypeError as exc:
        raise ConfigError(f"{type(cfg).__name__}: {exc}") from None


def load_toml(cls: type, path: Any) -> Any:
    """Read a config of class ``cls`` from a TOML file (nested configs as tables); errors name the file."""
    import tomllib
    from pathlib import Path

    p = Path(path)
    try:
        data = tomllib.loads(p.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file {p} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"config file {p} is a folder, not a TOML file") from None
    except OSError as exc:
        raise ConfigError(f"config file {p} cannot be read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"config file {p} is not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {p} is not valid TOML: {exc}") from None
    return from_dict(cls, data, str(p))


def to_commented_toml(cfg: Any, keep: Callable[[str], bool] | None = None) -> str:
    """The config as TOML, each field preceded by its doc and provenance tag as a comment.

    ``keep(path)`` (a dotted field path, ``world.world_seed``): only the fields it keeps are written, and a
    table none of whose fields is kept is left out; default every field."""
    import tomli_w

    def block(obj: Any, table: str | None) -> list[str]:
        lines: list[str] = []
        nested = []
        if table:
            doc = (type(obj).__doc__ or "").strip().splitlines()[0]
            lines += ["", f"[{table}]", f"# {doc}"]
        head = len(lines)
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                nested.append((f.name, v))
                continue
            if keep is not None and not keep(f"{table}.{f.name}" if table else f.name):
                continue
            lines.append(f"# {f.metadata.get('doc', '')} [{f.metadata.get('tag', '')}]")
            plain = (
                to_dict(v)
                if dataclasses.is_dataclass(v)
                else ([list(x) if isinstance(x, tuple) else x for x in v] if isinstance(v, tuple) else v)
            )
            lines.append(tomli_w.dumps({f.name: plain}).strip())
        if table and len(lines) == head:
            lines = []  # no field of this table is kept
        for name, v in nested:
            lines += block(v, f"{table}.{name}" if table else name)
        return lines

    return "\n".join(block(cfg, None)).strip() + "\n"


def field_path(cfg: Any, name: str) -> tuple[str, ...]:
    """The full path of a (dotted, or bare and unique) field name of a config.

    Raises:
        ConfigError: unknown or ambiguous.
    """
    paths = _nested_fields(type(cfg))
    if name in paths:
        return paths[name]
    matches = [p for k, p in paths.items() if k.split(".")[-1] == name]
    if not matches:
        raise ConfigError(f"unknown field {name!r}; {_closest_fields(name, paths)}")
    if len(matches) > 1:
        raise ConfigError(f"field {name!r} is ambiguous: {', '.join('.'.join(m) for m in matches)}")
    return matches[0]


def _closest_fields(name: str, paths: Mapping[str, tuple[str, ...]]) -> str:
    """``did you mean 'a' or 'b'?`` naming the fields closest to ``name`` (difflib; a bare name is matched to the
    fields' last parts too), or where the names are listed when none is close."""
    import difflib

    full = sorted(paths)
    close = difflib.get_close_matches(name, full, n=3, cutoff=0.75)
    if not close:
        by_last: dict[str, list[str]] = {}
        for k in full:
            by_last.setdefault(k.split(".")[-1], []).append(k)
        last = difflib.get_close_matches(name.split(".")[-1], sorted(by_last), n=3, cutoff=0.75)
        close = [k for b in last for k in by_last[b]][:3]
    if close:
        return "did you mean " + " or ".join(repr(c) for c in close) + "?"
    return f"no field is close (`sgim-repro config show` lists all {len(full)} with their docs)"


def apply_values(cfg: Any, values: Mapping[str, Any]) -> Any:
    """Set fields (dotted or bare unique names) to already-parsed values; validated like the constructor."""
    return _set_paths(cfg, [(field_path(cfg, name), value) for name, value in values.items()])


def differences(cfg: Any, base: Any) -> dict[str, Any]:
    """The dotted fields where ``cfg`` differs from ``base`` (same class), with ``cfg``'s plain values."""

    def flat(d: dict, prefix: str = "") -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in d.items():
            if isinstance(v, dict) and k not in ("env_options",):
                out |= flat(v, f"{prefix}{k}.")
            else:
                out[f"{prefix}{k}"] = v
        return out

    a, b = flat(to_dict(cfg)), flat(to_dict(base))
    return {k: v for k, v in a.items() if b.get(k, dataclasses.MISSING) != v}


def override_text(name: str, value: Any) -> str:
    """A ``--set`` argument that sets ``name`` to ``value`` (TOML literal syntax, quoted for a shell)."""
    import tomli_w

    if isinstance(value, list) and all(isinstance(x, list) and len(x) == 2 for x in value) and value:
        value = {str(k): v for k, v in value}  # pairs: a TOML table
    text = tomli_w.dumps({"v": value}).strip()
    literal = (
        text.split("=", 1)[1].strip()
        if not text.startswith("[v]")
        else "{" + ", ".join(line.strip() for line in text.splitlines()[1:]) + "}"
    )
    return f"--set '{name}={literal}'" if any(c in literal for c in " \"'[{") else f"--set {name}={literal}"


def get_value(cfg: Any, name: str) -> Any:
    """The value of a (dotted or bare unique) field."""
    v = cfg
    for part in field_path(cfg, name):
        v = getattr(v, part)
    return v
