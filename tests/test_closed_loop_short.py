"""Accuracy regression of the image front end in the closed loop, against a committed baseline.

A bit-exact test catches a changed bit; these catch a changed landing. The default bit-accurate
front end flies the "short" scenario (ML phase 2 from ~1280 m with the full initial error, so the
FFT pre-alignment runs, then OFs to touchdown) and must keep its match statistics and landing
error within the tolerances of ``studies/baselines/closed_loop_short.json``
(:data:`studies.baselines.closed_loop.TOLERANCES`). Regenerate the baseline on purpose with
``python -m studies.baselines.closed_loop --regenerate``.

The slow test flies the pristine paper scenario with both front ends on ``VISINAV_CLOSED_LOOP_SEEDS``
seeds (default 1; the issue's figures use 3-10).
"""

import os

import numpy as np
import pytest

from studies.baselines.closed_loop import TOLERANCES, compare, load_baseline, measure


@pytest.fixture(scope="module")
def short_fixed():
    return measure("fixed", "short", 0)


def test_short_descent_keeps_the_committed_baseline(short_fixed):
    base = load_baseline()
    bad = compare(short_fixed, base)
    assert not bad, "closed-loop accuracy regressed:\n" + "\n".join(bad)


def test_short_descent_lands_within_the_paper(short_fixed):
    assert short_fixed["touchdown_pos_m"] < 6.4 and short_fixed["touchdown_vel_mps"] < 0.16
    assert short_fixed["coarse_ok"] and short_fixed["ml_accepted"] > 2000


def test_compare_fails_on_degradations():
    base = load_baseline()
    assert compare(dict(base), base) == []
    worse = dict(base, ml_err_std_px=base["ml_err_std_px"] * 1.5)
    assert any(line.startswith("ml_err_std_px") for line in compare(worse, base))
    fewer = dict(base, ml_accepted=int(base["ml_accepted"] * 0.8))
    assert any(line.startswith("ml_accepted") for line in compare(fewer, base))
    far = dict(base, touchdown_pos_m=base["touchdown_pos_m"] * 3 + 1.0)
    assert any(line.startswith("touchdown_pos_m") for line in compare(far, base))
    lost = dict(base, coarse_ok=False)
    assert any(line.startswith("coarse_ok") for line in compare(lost, base))
    assert any("not measured" in line for line in compare(dict(base, of_err_std_px=float("nan")), base))
    assert set(TOLERANCES) <= set(base)


@pytest.mark.slow
def test_pristine_descents_float_and_fixed():
    seeds = range(int(os.environ.get("VISINAV_CLOSED_LOOP_SEEDS", "1")))
    pos = {"float": [], "fixed": []}
    for kind in pos:
        for s in seeds:
            m = measure(kind, "pristine", s)   # the regression world (the map is the truth)
            assert m["coarse_ok"], (kind, s)
            pos[kind].append((m["touchdown_pos_m"], m["touchdown_vel_mps"]))
    for kind, v in pos.items():
        med = np.median(np.array(v), axis=0)
        assert med[0] < 6.4 and med[1] < 0.16, (kind, v)
    # the 16-bit design within 5 % of float (plus 5 cm: the errors are centimetres)
    assert np.median([p for p, _ in pos["fixed"]]) <= 1.05 * np.median([p for p, _ in pos["float"]]) + 0.05
