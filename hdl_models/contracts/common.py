"""What the stage contracts share: the configuration check of a stage call, the checks of a
configuration's integer and number fields, and the real values of a result's raw words.

A result carries raw integers with their format when fixed and float64 values (format None)
when float; every ``*_value`` accessor converts the same way, here.
"""

from __future__ import annotations

import math

import numpy as np

from fixedpoint import Format, to_float
from fixedpoint.errors import ConfigError


def check_section(cfg, cls: type, error: type[Exception], what: str, *, default: bool = True):
    """``cfg`` if it is a ``cls``; ``cls()`` (the default design's section) for None when
    ``default``; else ``error`` saying that cfg must be ``what``."""
    if cfg is None and default:
        return cls()
    if not isinstance(cfg, cls):
        raise error(f"cfg must be {what}, got {type(cfg).__name__}")
    return cfg


def check_int(section: str, name: str, v, lo: int, hi: int, why: str = "") -> None:
    """ConfigError ``section.name must be an integer in lo..hi{why}, got v`` unless ``v`` is an
    int (a bool is not: ``true`` in a TOML file is no word length) with lo <= v <= hi."""
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ConfigError(f"{section}.{name} must be an integer in {lo}..{hi}{why}, got {v!r}")


def check_number(section: str, name: str, v, lo: float, hi: float, *, lo_open: bool = True,
                 error: type[Exception] = ConfigError) -> None:
    """``error`` (a ConfigError unless the value is a call's argument) unless ``v`` is a finite
    int or float (not a bool) in (lo, hi], or [lo, hi] when not ``lo_open``."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise error(f"{section}.{name} must be a finite number, got {v!r}")
    if (v <= lo if lo_open else v < lo) or v > hi:
        raise error(f"{section}.{name} must be in {'(' if lo_open else '['}{lo}, {hi}], got {v}")


def check_bool(section: str, name: str, v, error: type[Exception] = ConfigError) -> None:
    """``error`` unless ``v`` is True or False (a string "no" would count as true)."""
    if not isinstance(v, bool):
        raise error(f"{section}.{name} must be true or false, got {v!r}")


def check_signed_formats(cfg, section: str, names: tuple, example: str, why: str = "") -> None:
    """ConfigError ``section.name: ...`` unless each field ``name`` of ``cfg`` is a signed Format
    (``example``: one in the error's words; ``why``: what needs the sign)."""
    for name in names:
        f = getattr(cfg, name)
        if not isinstance(f, Format):
            raise ConfigError(f"{section}.{name}: must be a format like {example!r}, got {f!r}")
        if not f.signed:
            raise ConfigError(f"{section}.{name}: must be signed{why}, got {f}")


def real_value(raw, fmt: Format | None) -> np.ndarray:
    """``raw`` in its format as float64 (exact below 2**53), or ``raw`` as is when ``fmt`` is None."""
    return raw if fmt is None else to_float(raw, fmt)


def value_property(raw: str, fmt: str, doc: str) -> property:
    """A read-only property: field ``raw`` through :func:`real_value` with field ``fmt``."""
    return property(lambda self: real_value(getattr(self, raw), getattr(self, fmt)), doc=doc)
