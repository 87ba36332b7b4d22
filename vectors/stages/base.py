"""What a stage adapter provides to the vector tools.

A stage adapter binds one bit-accurate model of ``hdl_models`` to the vector-file contract: its
ports (names, directions, formats, shapes), a seeded generator of realistic input cases, and the
model run itself. The configuration it reads is one section of the hardware design
(:class:`hdl_models.config.FrontendConfig`), recorded in the manifest exactly as used, so that
``check`` re-runs the model under the same configuration.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from fixedpoint import Format
from fixedpoint.settings import from_dict, to_dict
from hdl_models.config import FrontendConfig

from ..format import Port, VectorError

#: the port formats every adapter uses: an 8-bit pixel, a per-case 16-bit count
U8 = Format(8, 0, False)
COUNT16 = Format(16, 0, False)


@dataclass(frozen=True)
class PortSpec:
    """A port's name, direction and format; the shape comes from the data."""

    name: str
    dir: str
    fmt: Format


class Stage(ABC):
    """Base of the stage adapters. Subclasses set ``name``, ``section``, ``description``."""

    name: str = ""
    section: str = ""  # the FrontendConfig field this stage reads
    description: str = ""

    # -- configuration ---------------------------------------------------------------------
    def config(self, design: FrontendConfig):
        return getattr(design, self.section)

    def config_to_dict(self, cfg) -> dict:
        return to_dict(cfg)

    def config_from_dict(self, data: dict):
        return from_dict(type(getattr(FrontendConfig(), self.section)), data, self.section)

    # -- ports and data ----------------------------------------------------------------------
    @abstractmethod
    def port_specs(self, cfg) -> list[PortSpec]:
        """Every port, inputs first, with its format under ``cfg``."""

    @abstractmethod
    def random_inputs(self, cfg, cases: int, rng: np.random.Generator) -> dict:
        """Seeded realistic input cases: raw int64 arrays by in-port name, first axis the case."""

    @abstractmethod
    def run(self, cfg, inputs: dict) -> tuple[dict, dict]:
        """Run the model on raw inputs; returns (outputs by port name, status)."""

    def input_shapes(self, cfg) -> dict:
        """The shape of each in port after the case axis, as its documentation gives it: a tuple
        of ints (a fixed size) and names (any size >= 1, the same name the same size), e.g.
        ``{"x": ("L",)}`` for ``[N, L]``. Ports not listed are checked by the stage itself."""
        return {}

    def validate_inputs(self, cfg, inputs: dict) -> dict:
        """Check user-supplied inputs (names, dtypes, ranges, case axis, the documented shapes);
        returns int64 arrays."""
        from fixedpoint.errors import FixedPointError
        from fixedpoint.ops import as_raw

        specs = {p.name: p for p in self.port_specs(cfg) if p.dir == "in"}
        missing = sorted(set(specs) - set(inputs))
        extra = sorted(set(inputs) - set(specs))
        if missing:
            raise VectorError(f"stage {self.name}: inputs lack port(s) {', '.join(missing)} "
                              f"(expected: {', '.join(specs)})")
        if extra:
            raise VectorError(f"stage {self.name}: unknown input port(s) {', '.join(extra)} "
                              f"(expected: {', '.join(specs)})")
        out = {}
        cases = set()
        for name, spec in specs.items():
            a = np.asarray(inputs[name])
            if a.dtype.kind not in "iu":
                raise VectorError(f"stage {self.name}: input {name} must hold raw integers, got dtype {a.dtype}")
            if a.ndim < 1:
                raise VectorError(f"stage {self.name}: input {name} needs a case axis")
            try:
                out[name] = as_raw(a, spec.fmt, f"input {name} ({spec.fmt})")
            except FixedPointError as exc:
                raise VectorError(f"stage {self.name}: {exc}") from None
            cases.add(a.shape[0])
        if len(cases) != 1:
            raise VectorError(f"stage {self.name}: inputs disagree on the number of cases: {sorted(cases)}")
        if cases == {0}:
            raise VectorError(f"stage {self.name}: the inputs hold 0 cases (a set needs at least one)")
        sizes = {}
        for name, dims in self.input_shapes(cfg).items():
            a = out[name]
            doc = "[" + ", ".join(["N", *map(str, dims)]) + "]"
            ok = a.ndim == 1 + len(dims)
            for d, n in zip(dims, a.shape[1:] if ok else ()):
                if isinstance(d, str):
                    ok = ok and n >= 1 and sizes.setdefault(d, n) == n
                else:
                    ok = ok and n == d
            if not ok:
                raise VectorError(f"stage {self.name}: input {name} must be {doc}, got shape {list(a.shape)}")
        return out

    def ports(self, cfg, arrays: dict) -> list[tuple[Port, np.ndarray]]:
        """(Port, array) pairs for writing, in the order of :meth:`port_specs`."""
        from ..format import port_from_array

        return [port_from_array(s.name, s.dir, s.fmt, arrays[s.name]) for s in self.port_specs(cfg)]
