"""Seeded procedural detail: octaves of 2-D value noise as deterministic functions of ground position.

The terrain's fractal height detail and the albedo texture below the resolution of the real data
are sums of *octaves*. Octave ``k`` is lattice value noise with lattice spacing ``spacing_k`` (m),
peak amplitude ``amp_k``, rotated by a random angle and shifted by a random offset (so that octaves
share no grid axes). Lattice values come from an integer hash of (cell, octave, seed): the detail
is a pure function of (north, east) and the seed, identical in every map, at every resolution,
and in every rendered frame.

Band limits. A raster of spacing ``m`` includes octave ``k`` only if ``spacing_k >= factor * m``
(factor 2 for maps: at least two samples per lattice cell); the renderer adds the finer octaves per
pixel, each weighted by a fade from 0 (``spacing_k <= w``) to 1 (``spacing_k >= 2 w``), ``w`` the
pixel's ground footprint, so the images are not aliased and still have texture down to the
camera's resolution.

Two kinds of octave: *linear* (``amp * noise``, smooth mottling) and *cover* (``-amp * (s - mean)``
with ``s = smoothstep(0.3, 0.5, noise)``: sharp-edged dark patches over about a sixth of the
ground, like scrub, rocks and their shadows; zero mean, so fading an octave out does not change
the mean brightness). Cover octaves give the images corners to track at every scale. Their sharp
edges carry frequencies above the lattice's, so for every band limit a cover octave counts as
half its lattice spacing (its *band* spacing).

An octave table is a float64 array (K, 9) of
``[spacing, amp, cos(rot), sin(rot), off_u, off_v, kind, mean, band]`` sorted by decreasing band
spacing (kind 0 linear, 1 cover), plus one uint64 ``salt`` for the table. The band limits above
compare ``band`` (not ``spacing``) with the raster spacing or the pixel footprint.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .kernels import cover_mean, lattice_value, octave_sum, octave_sum_faded, value_noise

__all__ = ["Octaves", "make_octaves", "octave_table", "octave_sum", "octave_sum_faded", "lattice_value", "value_noise"]

@dataclasses.dataclass(frozen=True, eq=False)
class Octaves:
    """An octave table (see the module docstring) and its salt."""

    table: np.ndarray  # (K, 9) float64
    salt: np.uint64

    @property
    def spacings(self) -> np.ndarray:
        return self.table[:, 0]

    @property
    def bands(self) -> np.ndarray:
        return self.table[:, 8]

    @property
    def amplitudes(self) -> np.ndarray:
        return self.table[:, 1]


def make_octaves(rng: np.random.Generator, max_spacing: float, min_spacing: float, amp0: float,
                 hurst: float, kind: int = 0) -> np.ndarray:
    """Rows of an octave table: spacings ``max_spacing * 2^-k`` down to ``min_spacing`` (m),
    amplitude ``amp0 * (spacing / max_spacing)^hurst``, random rotations and offsets from ``rng``
    (drawn in this fixed order per octave: rotation, two offsets). ``kind`` 0 linear, 1 cover."""
    rows = []
    sp = float(max_spacing)
    if amp0 > 0:
        while sp >= min_spacing * (1.0 - 1e-12):
            rot = rng.uniform(0.0, 2.0 * np.pi)
            ou, ov = rng.uniform(0.0, 1024.0, size=2)
            band = sp if kind == 0 else 0.5 * sp
            rows.append([sp, amp0 * (sp / max_spacing) ** hurst, np.cos(rot), np.sin(rot), ou, ov, float(kind), 0.0,
                         band])
            sp *= 0.5
    return np.array(rows, dtype=np.float64).reshape(-1, 9)


def octave_table(rng: np.random.Generator, *parts: np.ndarray) -> Octaves:
    """Join rows from :func:`make_octaves` into one table sorted by decreasing band spacing, with a
    salt drawn from ``rng`` (after the rows were drawn) and the cover means filled in."""
    tab = np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1, 9) for p in parts], axis=0)
    order = np.argsort(-tab[:, 8], kind="stable")
    tab = np.ascontiguousarray(tab[order])
    salt = np.uint64(rng.integers(0, 2**63 - 1, dtype=np.int64))
    if np.any(tab[:, 6] == 1.0):
        # the transform is the same for every octave; its mean over the noise distribution too
        tab[tab[:, 6] == 1.0, 7] = cover_mean(np.uint64(12345), 250_000)
    tab.setflags(write=False)
    return Octaves(table=tab, salt=salt)
