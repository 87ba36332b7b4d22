"""The disk cache of the world's maps (sim.mapcache): a cached world's maps are the fresh ones
bit for bit; a corrupted, truncated or foreign file is detected, warned of and rebuilt, never
used; the key follows the configuration and the seed; writes are atomic (no temporary left)."""

import numpy as np
import pytest

import sim
from sim import mapcache
from sim.config import apply_overrides, scenario_config

# the paper world (a map product) with small maps, so that a build takes a fraction of a second
CFG = apply_overrides(scenario_config("paper"), {"terrain.fine_size": 240.0, "terrain.map_m_per_px": 40.0})
FIELDS = ("dem", "ortho", "log_albedo")


def _maps(seed=3, cfg=CFG):
    w = sim.World(cfg, seed)
    return w, (w.terrain, w.fine_map)


def _same(a, b):
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and np.array_equal(x, y), f
    assert (a.m_per_px, a.north0, a.east0) == (b.m_per_px, b.north0, b.east0)


@pytest.fixture
def fresh(monkeypatch):
    monkeypatch.setenv("VISINAV_CACHE", "off")
    return _maps()[1]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("VISINAV_CACHE", str(tmp_path))
    return tmp_path / "maps"


def _no_build(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("the map was built, not read from the cache")

    monkeypatch.setattr(sim.world, "make_map", boom)
    monkeypatch.setattr(sim.world, "footprint_map", boom)


def test_cached_world_equals_a_freshly_built_one_bit_for_bit(fresh, cache, monkeypatch, capsys):
    w1, built = _maps()
    files = sorted(p.name for p in cache.iterdir())
    assert [f.split("-")[0] for f in files] == ["coarse", "fine", "ml2", "surface"]
    _no_build(monkeypatch)
    w2, read = _maps()
    for a, b, c in zip(fresh, built, read):
        _same(a, b)
        _same(a, c)
    assert read[1].surface is w2.surface and read[1].product is w2.map_product and read[1].local is w2.local
    assert not read[0].dem.flags.writeable
    assert capsys.readouterr().err == ""
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]  # no temporary left behind
    # the cached ML phase 2 start: the same fine-map centre as without the cache
    monkeypatch.setenv("VISINAV_CACHE", "off")
    w0 = sim.World(CFG, 3)
    assert w0.fine_center_ne == w1.fine_center_ne == w2.fine_center_ne


@pytest.mark.parametrize("damage", ["flip", "truncate", "foreign", "empty"])
def test_a_damaged_cache_file_is_detected_and_rebuilt(fresh, cache, capsys, damage):
    _maps()
    fine = next(cache.glob("fine-*.npz"))
    coarse = next(cache.glob("coarse-*.npz"))
    data = fine.read_bytes()
    if damage == "flip":
        i = len(data) // 2
        fine.write_bytes(data[:i] + bytes([data[i] ^ 0x01]) + data[i + 1:])
    elif damage == "truncate":
        fine.write_bytes(data[: len(data) - 1000])
    elif damage == "foreign":
        fine.write_bytes(coarse.read_bytes())   # a valid file of another key
    else:
        fine.write_bytes(b"")
    capsys.readouterr()
    _, maps = _maps()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "map cache" in err[0] and fine.name in err[0] and "rebuilding" in err[0]
    _same(maps[1], fresh[1])
    _same(maps[0], fresh[0])
    # the rebuilt map was stored again, valid: the next world reads it silently
    _, again = _maps()
    assert capsys.readouterr().err == ""
    _same(again[1], fresh[1])


def test_a_payload_with_its_hash_recomputed_but_another_key_is_refused(cache, capsys):
    _maps()
    fine = next(cache.glob("fine-*.npz"))
    head, _, payload = fine.read_bytes().partition(b"\n")
    magic, key, digest = head.split(b" ")
    fake = ("0" * 64).encode()
    fine.write_bytes(b" ".join([magic, fake, digest]) + b"\n" + payload)
    capsys.readouterr()
    _maps()
    assert "bad header" in capsys.readouterr().err


def test_key_follows_config_and_seed():
    d = mapcache.code_version()
    assert d == mapcache.code_version()
    from fixedpoint.settings import to_dict

    base = mapcache.map_key(to_dict(CFG), 3, "fine", {"size": 240})
    assert base == mapcache.map_key(to_dict(CFG), 3, "fine", {"size": 240})
    assert base != mapcache.map_key(to_dict(CFG), 4, "fine", {"size": 240})
    other = apply_overrides(CFG, {"map_product.scale": 0.5})
    assert base != mapcache.map_key(to_dict(other), 3, "fine", {"size": 240})
    assert base != mapcache.map_key(to_dict(CFG), 3, "coarse", {"size": 240})


def test_cache_off_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("VISINAV_CACHE", "off")
    assert mapcache.cache_dir() is None
    monkeypatch.setenv("HOME", str(tmp_path))
    _maps()
    assert not any(tmp_path.iterdir())


def test_cache_is_pruned_least_recently_used_first(tmp_path, monkeypatch):
    import os

    for i, name in enumerate(["a.npz", "b.npz", "c.npz", "d.npz"]):
        (tmp_path / name).write_bytes(b"x" * 100)
        os.utime(tmp_path / name, (10 + i, 10 + i))
    os.utime(tmp_path / "a.npz", (50, 50))       # used last: kept
    monkeypatch.setenv("VISINAV_CACHE_MAX_MB", str(250 / 1e6))
    mapcache.prune_cache(tmp_path, keep=tmp_path / "b.npz")   # b: just written, never deleted
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz", "b.npz"]


def test_a_cache_hit_marks_the_file_used(cache):
    import os

    _maps()
    for p in cache.iterdir():
        os.utime(p, (1, 1))
    _maps()
    assert all(p.stat().st_mtime > 1e9 for p in cache.iterdir())
