"""Input checks for images, shared by every stage contract (and the front end).

Two rules, one per kind of input:

- :func:`check_u8` / :func:`stack_u8`: an *image* handed to a stage by the pipeline is a uint8
  array ([rows, cols], or a batch [N, rows, cols]); any other dtype is refused rather than
  converted, so a float image is never silently truncated (warp, NCC, Harris, the ML matcher).
- :func:`check_grey_levels`: an *image port* read back from a vector set or built by a test is an
  integer array whose values are grey levels 0..255 in any integer dtype (int64 in vector
  files); it is returned as int64, the word the datapath computes in (the FFT matcher).

Each check raises the caller's error class with a message that names the input (``what``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["check_u8", "stack_u8", "check_grey_levels"]


_KINDS = {(2,): "a 2-D uint8 image [rows, cols]", (3,): "uint8 images [N, rows, cols]",
          (2, 3): "a 2-D uint8 image [rows, cols] or a batch of them [N, rows, cols]"}


def check_u8(a, what: str, error: type[Exception], *, ndims: tuple[int, ...] = (2,), min_side: int = 1,
             require_array: bool = False) -> np.ndarray:
    """``a`` as a C-contiguous uint8 array with ``a.ndim`` in ``ndims`` (``(2,)``, ``(3,)`` or
    ``(2, 3)``) and every image side at least ``min_side``; ``error`` naming the problem
    otherwise. ``require_array``: refuse anything that is not a numpy array already (a list of
    rows is not an image)."""
    kind = _KINDS[tuple(ndims)]
    if require_array and not isinstance(a, np.ndarray):
        raise error(f"{what} must be {kind}, got {type(a).__name__}")
    a = np.asarray(a)
    if a.dtype != np.uint8:
        raise error(f"{what} must be {kind}, got dtype {a.dtype}"
                    + (" (convert grey levels with np.uint8 after checking their range)" if a.dtype.kind in "iuf"
                       else ""))
    if a.ndim not in ndims or min(a.shape[-2:], default=0) < min_side:
        least = f" of at least {min_side}x{min_side} pixels" if min_side > 1 else ", not empty"
        raise error(f"{what} must be {kind}{least}, got shape {a.shape}")
    return np.ascontiguousarray(a)


def stack_u8(images, what: str, error: type[Exception]) -> tuple[np.ndarray, bool]:
    """A batch [N, rows, cols] uint8 from one array ([rows, cols] or [N, rows, cols]) or a sequence
    of equal-sized 2-D arrays; returns (batch, ``images`` was one image)."""
    if isinstance(images, (list, tuple)):
        if not images:
            raise error(f"{what}: an empty batch")
        arrs = [np.asarray(a) for a in images]
        for i, a in enumerate(arrs):
            if a.ndim != 2:
                raise error(f"{what} {i} must be 2-D, got shape {a.shape}")
        shapes = sorted({a.shape for a in arrs})
        if len(shapes) > 1:
            raise error(f"{what} of different sizes in one batch: {shapes[0]} and {shapes[1]}; "
                        f"one call takes one size (group them by size)")
        a = np.stack(arrs)
        single = False
    else:
        a = np.asarray(images)
        if a.ndim not in (2, 3):
            raise error(f"{what} must be [rows, cols] or [N, rows, cols], got shape {a.shape}")
        single = a.ndim == 2
        if single:
            a = a[None]
    return check_u8(a, what, error, ndims=(3,)), single


def check_grey_levels(a, what: str, error: type[Exception], as_int64: bool = True) -> np.ndarray:
    """A 2-D array of integers 0..255 (any integer dtype but bool) as C-contiguous int64, or
    (``as_int64=False``) checked and returned as given - for a caller that only compares it."""
    a = np.asarray(a)
    if a.dtype.kind not in "iu" or a.dtype == np.bool_:
        raise error(f"{what} must be an 8-bit image of integers 0..255, got dtype {a.dtype}")
    if a.ndim != 2:
        raise error(f"{what} must be a 2-D image, got shape {a.shape}")
    if a.size and a.dtype != np.uint8 and (int(a.min()) < 0 or int(a.max()) > 255):  # (uint8: in range)
        raise error(f"{what} values must lie in 0..255, got {int(a.min())}..{int(a.max())}")
    return np.ascontiguousarray(a, dtype=np.int64) if as_int64 else a
