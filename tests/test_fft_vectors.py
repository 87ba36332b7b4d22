"""Vector sets of ``fft2`` and ``fft_match``: emit and check through the CLI, the contract's ports
and exponent relation, the configuration recorded as used, a flipped bit found in the block where
it is, and one-line errors for bad designs."""

import json

import numpy as np
import pytest

from studies.cli import main
from vectors import check_vector_set, read_vector_set
from vectors.emit import emit_vector_set


@pytest.fixture(scope="module")
def fft2_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("v") / "fft2"
    assert main(["vectors", "emit", "fft2", "--cases", "6", "--seed", "7", "--out", str(out)]) == 0
    return out


def test_fft2_set_is_the_contract(fft2_set):
    vs = read_vector_set(fft2_set)
    m = vs.manifest
    assert m["stage"] == "fft2" and m["cases"] == 6
    # the configuration as used: the design's core at its vector size
    assert m["config"]["size"] == m["config"]["vector_size"] == 64
    assert m["config"]["scaling"] == "BLOCK_FLOATING_POINT"
    assert vs.data["in_re"].shape == vs.data["out_re"].shape == (6, 64, 64)
    assert vs.data["exponent"].shape == (6,) and vs.ports["exponent"].fmt.signed
    frac = vs.ports["out_re"].fmt.frac
    fin = vs.ports["in_re"].fmt.frac
    for c in range(6):  # X ~= (out_re + j out_im) 2**-frac 2**exponent, X = numpy.fft.fft2(inputs)
        x = (vs.data["in_re"][c] + 1j * vs.data["in_im"][c]) * 2.0 ** -fin
        X = np.fft.fft2(x)
        got = (vs.data["out_re"][c] + 1j * vs.data["out_im"][c]) * 2.0 ** (int(vs.data["exponent"][c]) - frac)
        assert np.linalg.norm(got - X) <= 1e-3 * np.linalg.norm(X) + 1e-3
    assert check_vector_set(fft2_set).ok


def test_check_names_the_block_of_a_flipped_bit(fft2_set, tmp_path):
    import shutil

    from vectors.stages.fft2 import STAGE

    bad = tmp_path / "bad"
    shutil.copytree(fft2_set, bad)
    real = type(STAGE).run

    def broken(self, cfg, inputs):
        out, status = real(self, cfg, inputs)
        out["col_in_re"] = out["col_in_re"].copy()
        out["col_in_re"][2, 5, 9] ^= 1  # a transpose-memory read error
        return out, status

    type(STAGE).run = broken
    try:
        res = check_vector_set(bad)
    finally:
        type(STAGE).run = real
    assert not res.ok and res.first["port"] == "col_in_re" and res.first["case"] == 2
    assert res.mismatches == {"col_in_re": 1}


def test_fft_match_set_roundtrip(tmp_path):
    out = tmp_path / "m"
    assert main(["vectors", "emit", "fft_match", "--cases", "5", "--seed", "3", "--out", str(out)]) == 0
    vs = read_vector_set(out)
    cfg = vs.manifest["config"]
    assert cfg["template_size"] == 16 and cfg["fft"]["size"] == 64
    assert vs.data["template"].shape == (5, 16, 16) and vs.data["map"].shape == (5, 64, 64)
    assert vs.data["offset"].shape == (5, 2) and vs.data["peak"].shape == (5,)
    assert vs.data["score"].shape == (5, 49, 49)
    names = [p["name"] for p in vs.manifest["ports"]]
    for port in ("map_re", "template_re", "cross_re", "corr_fft_re", "corr", "score", "overflow"):
        assert port in names
    # the offset is the argmax of the score port, the peak its value
    for c in range(5):
        s = vs.data["score"][c]
        assert tuple(vs.data["offset"][c]) == np.unravel_index(np.argmax(s), s.shape)
        assert vs.data["peak"][c] == s.max()
    # case 3 has a flat patch in its map: some windows score exactly 0
    assert np.count_nonzero(vs.data["score"][3] == 0) > 0
    assert check_vector_set(out).ok
    assert main(["vectors", "check", str(out)]) == 0


def test_real_fft_set_holds_the_half_plane_and_checks(tmp_path):
    """A design with fft_match.real_fft: the spectra and the cross power are the half plane
    [N, M/2 + 1, M], the correlation the K rows read, and the set re-checks bit for bit."""
    (tmp_path / "d.toml").write_text("[fft_match]\nreal_fft = true\n")
    out = tmp_path / "r"
    assert main(["vectors", "emit", "fft_match", "--cases", "3", "--seed", "3", "--config", str(tmp_path / "d.toml"),
                 "--out", str(out)]) == 0
    vs = read_vector_set(out)
    assert vs.manifest["config"]["real_fft"] is True
    for port in ("map_re", "template_im", "cross_re"):
        assert vs.data[port].shape == (3, 33, 64)
    assert vs.data["corr_fft_re"].shape == (3, 49, 64) and vs.data["score"].shape == (3, 49, 49)
    assert check_vector_set(out).ok


def test_design_file_and_user_inputs(tmp_path):
    cfg = tmp_path / "d.toml"
    cfg.write_text('[fft]\nscaling = "scaled"\nschedule = [1, 1, 0, 1, 1]\nsize = 32\nvector_size = 32\n'
                   'input = "s12.11"\ntwiddle_width = 12\ntranspose_width = 14\noverflow = "wrap"\n')
    rng = np.random.default_rng(0)
    re = rng.integers(-2048, 2048, (3, 32, 32))
    np.savez(tmp_path / "in.npz", in_re=re, in_im=np.zeros_like(re))
    out = tmp_path / "u"
    rc = main(["vectors", "emit", "fft2", "--config", str(cfg), "--inputs", str(tmp_path / "in.npz"),
               "--out", str(out)])
    assert rc == 0
    vs = read_vector_set(out)
    assert vs.manifest["inputs"] == "user" and np.array_equal(vs.data["in_re"], re)
    assert vs.manifest["config"]["schedule"] == [1, 1, 0, 1, 1]
    assert vs.manifest["status"]["overflowed_cases"] == int(np.count_nonzero(vs.data["overflow"]))
    assert check_vector_set(out).ok


@pytest.mark.parametrize("toml,msg", [
    ('[fft]\nsize = 1000\n', "fft.size must be a power of two in 8..4096, got 1000"),
    ('[fft]\nsize = 8192\n', "fft.size must be a power of two in 8..4096"),
    ('[fft]\nscaling = "scaled"\nschedule = [1, 1]\n', "fft.schedule has 2 shifts but a 1024-point transform has 10"),
    ('[fft]\nscaling = "scaled"\nschedule = [1, 1, 1, 1, 1, 1, 1, 1, 1, 4]\n', r"fft.schedule\[9\] = 4"),
    ('[fft]\nscaling = "scaled"\nschedule = [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n',
     "fft.schedule has 10 shifts for size 1024, but vectors are emitted at fft.vector_size = 64"),
    ('[fft]\nschedule = [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n', "only applies to SCALED"),
    ('[fft]\ntwiddle_width = 40\n', "fft.twiddle_width must be in 8..32"),
    ('[fft]\ninput = "u16.15"\n', "fft.input must be signed"),
    ('[fft]\ninput = "s32.31"\ntwiddle_width = 32\n', "needs 65-bit butterfly sums"),
    ('[fft]\nrounding = "half_up"\n', "fft.rounding must be TRUNCATE or HALF_EVEN"),
    ('[fft]\nscaling = "unscaled"\ntwiddle_width = 8\ntranspose_width = 38\n', "exceeds 48 bits"),
    ('[fft_match]\ntemplate_size = 2000\n', "fft_match.template_size must be in 2..1024"),
    ('[fft_match.fft]\nsize = 100\n', "fft_match.fft.size must be a power of two"),
])
def test_bad_design_is_one_line_and_exit_2(tmp_path, capsys, toml, msg):
    import re

    cfg = tmp_path / "d.toml"
    cfg.write_text(toml)
    stage = "fft_match" if "fft_match" in toml else "fft2"
    rc = main(["vectors", "emit", stage, "--cases", "1", "--seed", "1", "--config", str(cfg),
               "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and re.search(msg, err), err
    assert not (tmp_path / "o").exists()


def test_same_seed_same_bytes(tmp_path):
    a, _ = emit_vector_set("fft_match", tmp_path / "a", cases=2, seed=9)
    b, _ = emit_vector_set("fft_match", tmp_path / "b", cases=2, seed=9)
    ma = json.loads((a / "manifest.json").read_text())
    mb = json.loads((b / "manifest.json").read_text())
    assert [p["sha256"] for p in ma["ports"]] == [p["sha256"] for p in mb["ports"]]
