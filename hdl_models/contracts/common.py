"""What the stage contracts share: the configuration check of a stage call and the real values
of a result's raw words.

A result carries raw integers with their format when fixed and float64 values (format None)
when float; every ``*_value`` accessor converts the same way, here.
"""

from __future__ import annotations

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
