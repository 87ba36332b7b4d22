"""The reciprocal-square-root unit's NEWTON algorithm (seed ROM + Newton; hdl_models.units.rsqrt), which
normalizes the NCC scores: accuracy per field, the ROM, errors. Bit-exact checks: tests/test_units.py."""

import math

import numpy as np
import pytest

from fixedpoint import Rounding
from fixedpoint.errors import ConfigError
from hdl_models.units.lod import msb_index
from hdl_models.units.rsqrt import RsqrtConfig, lut_for, max_relative_error, rsqrt, rsqrt_lut


def test_default_accuracy_and_the_effect_of_each_field():
    assert max_relative_error(RsqrtConfig()) < 2.0 ** -18.5
    seed_only = max_relative_error(RsqrtConfig(newton_steps=0))
    assert 2.0 ** -11 < seed_only < 2.0 ** -9.5  # the seed ROM alone: about 2**-lut_bits
    assert max_relative_error(RsqrtConfig(lut_bits=6, newton_steps=0)) > 4 * seed_only
    two = max_relative_error(RsqrtConfig(newton_steps=2, frac=26))
    assert two < 2.0 ** -24  # a second step squares the error again, down to the datapath's LSBs


def test_seed_rom_is_the_minimax_constant_of_each_interval():
    L, F = 6, 16
    rom = rsqrt_lut(L, F)
    assert rom.shape == (3 * 2 ** (L - 2),)  # the lowest quarter of addresses never occurs
    for i, v in enumerate(rom):
        a0 = (i + 2 ** (L - 2)) * 2.0 ** (2 - L)
        b0 = a0 + 2.0 ** (2 - L)
        y = v / 2.0 ** F
        # equal and opposite relative errors at both ends, up to the ROM word's rounding
        assert abs((y * math.sqrt(a0) - 1) + (y * math.sqrt(b0) - 1)) < 2 * 2.0 ** -F * math.sqrt(b0)
    assert not lut_for(RsqrtConfig()).flags.writeable


def test_values_of_any_scale_and_format():
    cfg = RsqrtConfig()
    x = np.array([1, 2, 3, 4, 5, 1000, 441 * 441 * 65025 // 4, (1 << 47) - 1, 7])
    for xf in (0, 12, 30, -4):
        y, k = rsqrt(x, xf, cfg)
        approx = y * 2.0 ** -(cfg.frac + k.astype(np.float64))
        exact = 1 / np.sqrt(x * 2.0 ** -xf)
        assert np.all(np.abs(approx / exact - 1) < 2.0 ** -18.5)
    y, k = rsqrt(np.array([0, -3]), 0, cfg)
    assert y.tolist() == [0, 0] and k.tolist() == [0, 0]


def test_msb_index():
    for v in [1, 2, 3, 255, 256, (1 << 40) + 1, (1 << 62) + 5]:
        assert msb_index(v) == v.bit_length() - 1


@pytest.mark.parametrize("kw,msg", [({"frac": 40}, "rsqrt.frac"), ({"lut_bits": 1}, "rsqrt.lut_bits"),
                                    ({"newton_steps": 9}, "rsqrt.newton_steps"), ({"rounding": 3}, "Rounding")])
def test_config_errors(kw, msg):
    with pytest.raises(ConfigError, match=msg):
        RsqrtConfig(**kw)


def test_rounding_is_a_field():
    a = rsqrt(np.arange(1, 5000), 0, RsqrtConfig(rounding=Rounding.TRUNCATE))[0]
    b = rsqrt(np.arange(1, 5000), 0, RsqrtConfig(rounding=Rounding.HALF_UP))[0]
    assert np.any(a != b) and np.all(np.abs(a - b) <= 2)
