"""Typed configuration: build frozen dataclasses from YAML mappings, naming bad keys.

Purpose
    ``build(Params, mapping, "modules.dke.params")`` fills a (possibly nested) frozen
    dataclass from a mapping. Unknown keys, missing required keys, values of the wrong
    type, numbers that are not finite and numbers outside a declared range raise
    ConfigError with the dotted path of the entry.
Assumptions
    Every float of a schema is a finite number: NaN and infinity are refused everywhere
    (a figure that means "no limit" is spelled with a large number or an explicit flag).
    A schema declares ranges with a class attribute ``LIMITS`` (a ClassVar mapping field
    name -> :class:`Limit`); a limit applies to a number and to every element of a tuple
    of numbers.
Limitations
    Type hints supported: float, int, bool, str, tuples and lists of those, Optional,
    dict/Mapping (not checked inside), nested dataclasses and Any.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import functools
import math
import types
import typing
from dataclasses import dataclass
from typing import Any
from collections.abc import Mapping


class ConfigError(ValueError):
    """A scenario entry is wrong; the message starts with its dotted path."""


def check_keys(mapping, known, path: str) -> None:
    """Refuse the first key of ``mapping`` not in ``known``: ``<path>.<key>: unknown key (known: ...)``."""
    for k in mapping:
        if k not in known:
            raise ConfigError(f"{path}.{k}: unknown key (known: {', '.join(sorted(known))})")


@dataclass(frozen=True)
class Limit:
    """Range of a number: ``gt``/``ge`` below, ``lt``/``le`` above (None: unbounded)."""

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None

    def check(self, value: float, path: str) -> None:
        """Raise ConfigError naming ``path`` when ``value`` is outside the range."""
        if self.gt is not None and not value > self.gt:
            raise ConfigError(f"{path}: must be > {self.gt:g}, got {value!r}")
        if self.ge is not None and not value >= self.ge:
            raise ConfigError(f"{path}: must be >= {self.ge:g}, got {value!r}")
        if self.lt is not None and not value < self.lt:
            raise ConfigError(f"{path}: must be < {self.lt:g}, got {value!r}")
        if self.le is not None and not value <= self.le:
            raise ConfigError(f"{path}: must be <= {self.le:g}, got {value!r}")


POSITIVE = Limit(gt=0.0)
NON_NEGATIVE = Limit(ge=0.0)


def finite(value: Any, path: str) -> float:
    """``value`` as a finite float, or ConfigError naming ``path`` (bools are not numbers)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{path}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{path}: must be a finite number, got {value!r}")
    return v


def _coerce(tp: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping, got {type(value).__name__}")
        return build(tp, value, path)
    if tp is float:
        return finite(value, path)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    if origin in (tuple, list):
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        inner = args[0] if args else Any
        return tuple(_coerce(inner, v, f"{path}[{i}]") for i, v in enumerate(value))
    if origin is typing.Union or origin is types.UnionType:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(args[0], value, path)
    if origin in (dict, collections.abc.Mapping) or tp in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping")
        return dict(value)
    return value


def _numbers(value: Any, path: str):
    """(path, number) of a number or of every number inside nested tuples."""
    if isinstance(value, (tuple, list)):
        for i, v in enumerate(value):
            yield from _numbers(v, f"{path}[{i}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield path, value


def _field_default(f):
    """The default value of a dataclass field (None when it has none)."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


@functools.cache
def _type_hints(cls) -> dict:
    """The evaluated annotations of a Params dataclass, once per class (evaluating them costs
    about a millisecond a class, and a run builds every module's Params)."""
    return typing.get_type_hints(cls)


def build(cls: type, mapping: Mapping[str, Any] | None, path: str, base=None):
    """Instantiate dataclass ``cls`` from ``mapping``; errors name ``path.key``.

    A nested mapping overrides only the keys it gives: the others keep the value of the
    enclosing default (``Control.terminal``'s own gains, not ``PhaseGains``' class defaults),
    so ``--set modules.gnc.params.control.terminal.lateral.kd=0.4`` changes that one gain.

    Parameters
    ----------
    cls : type
        A dataclass (nested dataclass fields are built from nested mappings).
    mapping : Mapping or None
        The YAML mapping; missing keys take ``base``'s values, or the dataclass defaults.
    path : str
        Dotted path of ``mapping`` in the scenario, e.g. ``"modules.gnc.params"``.
    base : instance of ``cls``, optional
        The values of the keys ``mapping`` does not give.

    Returns
    -------
    object
        The ``cls`` instance.

    Raises
    ------
    ConfigError
        An unknown or missing key, a value of the wrong type, a number that is not
        finite or outside ``cls.LIMITS``, or a ``__post_init__`` refusal; the message
        starts with the dotted path of the entry.
    """
    if mapping is not None and not isinstance(mapping, Mapping):
        raise ConfigError(f"{path}: expected a mapping, got {type(mapping).__name__}")
    mapping = dict(mapping or {})
    hints = _type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    check_keys(mapping, names, path)
    limits = getattr(cls, "LIMITS", None) or {}
    kwargs = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        tp = hints[f.name]
        if f.name in mapping:
            value = mapping[f.name]
            if dataclasses.is_dataclass(tp) and isinstance(value, Mapping):
                sub = getattr(base, f.name) if base is not None else _field_default(f)
                v = build(tp, value, f"{path}.{f.name}", base=sub if isinstance(sub, tp) else None)
            else:
                v = _coerce(tp, value, f"{path}.{f.name}")
            kwargs[f.name] = v
            if f.name in limits:
                for p, x in _numbers(v, f"{path}.{f.name}"):
                    limits[f.name].check(x, p)
        elif base is not None:
            kwargs[f.name] = getattr(base, f.name)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{path}.{f.name}: required key is missing")
    try:
        obj = cls(**kwargs)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{path}: {exc}") from exc
    return obj


def as_plain(obj: Any) -> Any:
    """A built params object as plain YAML data: the inverse of :func:`build`.

    A dataclass becomes a mapping of its init fields (in declaration order, nested
    dataclasses included), tuples and lists become lists, mappings become mappings in key
    order (whatever order they were written in), and numbers, strings, booleans and None
    stay as they are, so that ``build(cls, as_plain(obj), path) == obj``.

    Parameters
    ----------
    obj : object
        A params dataclass instance (or any value a params field may hold).

    Returns
    -------
    object
        dict, list, float, int, bool, str or None.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: as_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
    if isinstance(obj, Mapping):
        return {str(k): as_plain(obj[k]) for k in sorted(obj, key=str)}
    if isinstance(obj, (list, tuple)):
        return [as_plain(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, (str, int)):
        return obj
    if isinstance(obj, float):
        return float(obj)
    if hasattr(obj, "item"):  # a numpy scalar
        return as_plain(obj.item())
    raise TypeError(f"{type(obj).__name__} is not a params value")
