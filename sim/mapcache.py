"""An on-disk cache of the world's maps (the coarse footprint map and the fine map), and of the
two other costly pure functions of a world's (config, seed): the surface's real-data inputs and
the start time of ML phase 2 (where the fine map is centred).

A realistic map product costs seconds to make (truth sampling, error fields, shading, resampling,
JPEG) and is the same bytes every time for one (scenario configuration, seed), so a landing from
the command line reads it instead. Correctness rules:

* Key: SHA-256 of the exact inputs: the whole scenario configuration (not only the fields the
  maps read today: a field that starts to matter cannot be forgotten), the seed, the map's own
  arguments (resolution, centre, size), the source of every module that makes a map, and the
  versions of numpy, OpenCV and numba (their arithmetic is in the bytes).
* Verified on read: the file holds the SHA-256 of its payload and its key; a file that does not
  match (truncated, corrupted, another key) is rebuilt with a one-line warning, never used.
* Written atomically: a temporary file in the same directory, then ``os.replace``; concurrent
  writers of one key write the same content, and a reader sees one whole file or none.

Location: ``$VISINAV_CACHE`` (``off``, ``0`` or empty: no cache), else ``~/.cache/visinav``;
maps go under ``maps/``. Size: a realistic ``paper`` world's maps are ~67 MB; past
``$VISINAV_CACHE_MAX_MB`` (default 2048) the least recently used files are deleted after a write. Only the rasters (DEM, orthoimage, log-albedo) and the georeference are
stored; the :class:`sim.terrain.Map` is rebuilt around the live world's surface, frame, shading
and product objects.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["cache_dir", "cached_arrays", "cached_map", "map_key"]

_MAGIC = b"visinav-map-cache/1"
#: the modules whose code is in a map's bytes (a change to any of them invalidates every map)
_MAP_MODULES = ("world", "terrain", "mapping", "surface", "kernels", "noise", "shading", "frames", "planet", "config",
                "trajectory", "jet", "mapcache")
_ARRAYS = ("dem", "ortho", "log_albedo")


def cache_dir() -> Path | None:
    """The maps' cache directory, or None when caching is off (``VISINAV_CACHE=off``)."""
    env = os.environ.get("VISINAV_CACHE")
    if env is not None and env.strip().lower() in ("", "0", "off", "no", "false"):
        return None
    base = Path(env).expanduser() if env else Path.home() / ".cache" / "visinav"
    return base / "maps"


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in _MAP_MODULES:
        h.update(name.encode() + b"\0" + (here / f"{name}.py").read_bytes() + b"\0")
    import cv2
    import numba

    h.update(f"numpy {np.__version__} cv2 {cv2.__version__} numba {numba.__version__}".encode())
    return h.hexdigest()


def map_key(config_dict: dict, seed: int, kind: str, args: dict) -> str:
    """The cache key (hex SHA-256) of one map (see the module docstring)."""
    return _key({"config": config_dict, "seed": int(seed), "kind": kind, "args": args})


def _key(inputs: dict) -> str:
    blob = json.dumps({**inputs, "code": code_version()}, sort_keys=True, default=repr, allow_nan=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _warn(msg: str) -> None:
    print(f"visinav: map cache: {msg}", file=sys.stderr)


def _read(path: Path, key: str, names):
    """The stored rasters and georeference of ``key``, or None (absent or not valid: warned)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as e:
        _warn(f"cannot read {path} ({e}); rebuilding the map")
        return None
    head, sep, payload = data.partition(b"\n")
    parts = head.split(b" ")
    if not sep or len(parts) != 3 or parts[0] != _MAGIC or parts[1].decode(errors="replace") != key:
        _warn(f"{path.name} is not a cache file of this map (bad header); rebuilding it")
        return None
    if hashlib.sha256(payload).hexdigest().encode() != parts[2]:
        _warn(f"{path.name} does not match its stored hash (corrupted or truncated); rebuilding it")
        return None
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as z:
            arrays = {n: z[n] for n in names}
            meta = json.loads(bytes(z["meta"]).decode())
    except Exception as e:  # noqa: BLE001 - any unreadable payload is a cache miss, never an error
        _warn(f"{path.name} cannot be decoded ({type(e).__name__}); rebuilding it")
        return None
    if meta.get("key") != key:
        _warn(f"{path.name} holds another map's key; rebuilding it")
        return None
    return arrays, meta


def prune_cache(d: Path, keep: Path) -> None:
    # least recently used first (a hit touches its file) until the directory fits the limit
    try:
        limit = float(os.environ.get("VISINAV_CACHE_MAX_MB", "2048")) * 1e6
    except ValueError:
        limit = 2048e6
    try:
        files = [(p.stat().st_mtime, p.stat().st_size, p) for p in d.glob("*.npz")]
    except OSError:
        return
    total = sum(f[1] for f in files)
    for _, size, p in sorted(files, key=lambda f: f[0]):
        if total <= limit:
            break
        if p != keep:
            p.unlink(missing_ok=True)
            total -= size


def _write(path: Path, key: str, arrays: dict, meta: dict) -> None:
    buf = io.BytesIO()
    np.savez(buf, **arrays, meta=np.frombuffer(json.dumps({**meta, "key": key}).encode(), dtype=np.uint8))
    payload = buf.getvalue()
    head = b" ".join([_MAGIC, key.encode(), hashlib.sha256(payload).hexdigest().encode()]) + b"\n"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            # no fsync: a file torn by a crash fails its hash on read and is rebuilt
            with os.fdopen(fd, "wb") as f:
                f.write(head)
                f.write(payload)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        prune_cache(path.parent, path)
    except OSError as e:  # a read-only or full disk costs the next run a rebuild, not this one its map
        _warn(f"cannot write {path} ({e})")


def cached_arrays(kind: str, inputs: dict, names, build):
    """``(arrays, meta)`` as ``build()`` returns them (a dict of the arrays ``names`` and a dict of
    JSON values), from the cache when a valid file for ``kind`` and ``inputs`` (JSON values: all
    that the result depends on besides the code, which is in the key too) is there, else built and
    stored. The arrays read back are read-only."""
    d = cache_dir()
    if d is None:
        return build()
    key = _key({"kind": kind, **inputs})
    path = d / f"{kind}-{key[:32]}.npz"
    got = _read(path, key, names)
    if got is not None:
        try:
            os.utime(path)  # recently used: pruned last
        except OSError:
            pass
        for a in got[0].values():
            a.setflags(write=False)
        return got
    arrays, meta = build()
    _write(path, key, {n: arrays[n] for n in names}, meta)
    return arrays, meta


def cached_map(config_dict: dict, seed: int, kind: str, args: dict, build, local, surface, shading, product):
    """The map ``build()`` makes, from the cache when a valid file of its key is there (else built
    and stored). ``local``, ``surface``, ``shading`` and ``product`` are the live world's objects
    the returned :class:`sim.terrain.Map` refers to (those ``build`` uses)."""
    if cache_dir() is None:
        return build()
    made = []

    def make():
        m = build()
        made.append(m)
        return ({n: getattr(m, n) for n in _ARRAYS}, {"m_per_px": m.m_per_px, "north0": m.north0, "east0": m.east0})

    arrays, meta = cached_arrays(kind, {"config": config_dict, "seed": int(seed), "args": args}, _ARRAYS, make)
    if made:
        return made[0]
    from .terrain import Map

    return Map(dem=arrays["dem"], ortho=arrays["ortho"], log_albedo=arrays["log_albedo"],
               m_per_px=float(meta["m_per_px"]), north0=float(meta["north0"]), east0=float(meta["east0"]),
               local=local, surface=surface, shading=shading, product=product)
