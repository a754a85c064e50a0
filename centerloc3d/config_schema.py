"""A small declarative schema for YAML configs: unknown keys, wrong types and bad values are refused.

Sections are frozen dataclasses; each field may carry a check in its metadata
(``spec(gt=0)``, ``spec(choices=(...))``, ...). :func:`build` turns a parsed
YAML mapping into the dataclass tree and raises :class:`ConfigError` whose
message names the file and the dotted key. Ranges for randomisation are
written ``[low, high]`` (or one number for a fixed value).
"""
from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A config value is wrong; the message is one line naming the file and the key."""

    def __init__(self, path, key: str, message: str):
        self.path, self.key, self.message = str(path), key, message
        super().__init__(f"{path}: '{key}': {message}")


def spec(*, gt=None, ge=None, lt=None, le=None, choices=None, length=None, doc: str = ""):
    """Field metadata: numeric bounds (applied to every number of a value), allowed choices, list length."""
    return {"gt": gt, "ge": ge, "lt": lt, "le": le, "choices": choices, "length": length, "doc": doc}


@dataclasses.dataclass(frozen=True)
class Range:
    """A closed interval ``[low, high]`` to sample from (``low == high`` for a fixed value)."""

    low: float
    high: float

    def sample(self, rng) -> float:
        return float(self.low if self.low == self.high else rng.uniform(self.low, self.high))


def load_yaml(path) -> dict:
    """``yaml.safe_load`` a mapping; errors name the file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(path, "<file>", "file not found") from None
    except yaml.YAMLError as exc:
        raise ConfigError(path, "<file>", f"not valid YAML ({str(exc).splitlines()[0]})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(path, "<root>", f"must be a mapping, got {type(data).__name__}")
    return data


def build(cls, data, path, prefix: str = ""):
    """Build dataclass ``cls`` from mapping ``data`` (from the file ``path``)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(path, prefix or "<root>", f"must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(path, _join(prefix, key), f"unknown key (known keys: {known})")
    values = {}
    for name, f in fields.items():
        key = _join(prefix, name)
        if name in data:
            values[name] = _convert(hints[name], data[name], path, key, f.metadata)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(path, key, "required key is missing")
    obj = cls(**values)
    check = getattr(obj, "check", None)
    if check is not None:
        try:
            check()
        except ValueError as exc:
            raise ConfigError(path, prefix or "<root>", str(exc)) from None
    return obj


def _join(prefix: str, key) -> str:
    return f"{prefix}.{key}" if prefix else str(key)


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(tp, value, path, key, meta):
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        errors = []
        for a in inner:
            try:
                return _convert(a, value, path, key, meta)
            except ConfigError as exc:
                errors.append(exc)
        if len(errors) > 1 and all(e.key == key and e.message.startswith("must be ") for e in errors):
            # several alternatives (``bool | str``): one message naming them all
            options = " or ".join(e.message[len("must be "):].rsplit(", got ", 1)[0] for e in errors)
            raise ConfigError(path, key, f"must be {options}, got {value!r}")
        raise errors[-1]
    if dataclasses.is_dataclass(tp) and tp is not Range:
        return build(tp, value, path, key)
    if tp is Range:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value, value]
        if not (isinstance(value, list) and len(value) == 2):
            raise ConfigError(path, key, f"must be a number or [low, high], got {value!r}")
        lo, hi = (_number(float, v, path, key, meta) for v in value)
        if lo > hi:
            raise ConfigError(path, key, f"low {lo} is greater than high {hi}")
        return Range(lo, hi)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(path, key, f"must be a list, got {value!r}")
        if meta.get("length") is not None and len(value) != meta["length"]:
            raise ConfigError(path, key, f"must have {meta['length']} entries, got {len(value)}")
        item = args[0] if args else typing.Any
        return tuple(_convert(item, v, path, f"{key}[{i}]", meta) for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(path, key, f"must be a mapping, got {value!r}")
        choices = meta.get("choices")
        item = args[1] if len(args) == 2 else typing.Any
        out = {}
        for k, v in value.items():
            if choices and k not in choices:
                raise ConfigError(path, _join(key, k), f"unknown key (expected one of {', '.join(choices)})")
            out[k] = v if item is typing.Any else _convert(item, v, path, _join(key, k), meta)
        return out
    if tp in (int, float):
        return _number(tp, value, path, key, meta)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, key, f"must be true or false, got {value!r}")
        return value
    if tp is str:
        choices = meta.get("choices")
        if choices and (not isinstance(value, str) or value not in choices):
            text = choices[0] if len(choices) == 1 else f"one of {', '.join(choices)}"
            raise ConfigError(path, key, f"must be {text}, got {value!r}")
        if not isinstance(value, str):
            raise ConfigError(path, key, f"must be a string, got {value!r}")
        return value
    if tp is typing.Any:
        return value
    raise ConfigError(path, key, f"unsupported type {_type_name(tp)}")


def _number(tp, value, path, key, meta):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(path, key, f"must be a number, got {value!r}")
    if tp is int and not float(value).is_integer():
        raise ConfigError(path, key, f"must be an integer, got {value!r}")
    value = tp(value)
    if not math.isfinite(value):
        raise ConfigError(path, key, f"must be finite, got {value}")
    for op, bound, text in (("gt", meta.get("gt"), ">"), ("ge", meta.get("ge"), ">="), ("lt", meta.get("lt"), "<"), ("le", meta.get("le"), "<=")):
        if bound is None:
            continue
        ok = {"gt": value > bound, "ge": value >= bound, "lt": value < bound, "le": value <= bound}[op]
        if not ok:
            raise ConfigError(path, key, f"must be {text} {bound}, got {value}")
    return value
