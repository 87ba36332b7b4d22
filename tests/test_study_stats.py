"""studies.stats: bootstrap intervals on known distributions (coverage), paired comparisons."""

import numpy as np
import pytest

from studies.stats import BEYOND, UNRESOLVED, WITHIN, bootstrap_ci, compare, fmt_ci, paired_ci, paired_ratio_ci


def test_median_ci_covers_the_true_median_at_about_its_level():
    # exponential(1): true median ln 2; 300 samples of 40, each with its own 95 % interval
    rng = np.random.default_rng(1)
    hits = 0
    for k in range(300):
        x = rng.exponential(1.0, 40)
        ci = bootstrap_ci(x, n_boot=600, seed=k)
        assert ci["lo"] <= ci["est"] <= ci["hi"] and ci["n"] == 40
        hits += ci["lo"] <= np.log(2.0) <= ci["hi"]
    # binomial(300, 0.95) holds 95 % of its mass in ~[0.925, 0.975]; a percentile bootstrap of a
    # median runs slightly narrow, so the band is asymmetric; an interval half as wide would give ~0.7
    assert 0.88 <= hits / 300 <= 0.985


def test_mean_ci_width_shrinks_like_one_over_root_n():
    rng = np.random.default_rng(2)
    w = []
    for n in (25, 400):
        ci = bootstrap_ci(rng.normal(0.0, 1.0, n), "mean")
        w.append(ci["hi"] - ci["lo"])
    # 2 * 1.96 / sqrt(n): 0.784 and 0.196
    assert w[0] == pytest.approx(0.784, rel=0.2) and w[1] == pytest.approx(0.196, rel=0.2)


def test_rate_ci_matches_the_binomial():
    x = np.r_[np.ones(30), np.zeros(70)]  # 30 % of 100 units
    ci = bootstrap_ci(x, "mean")
    se = np.sqrt(0.3 * 0.7 / 100)
    assert ci["est"] == pytest.approx(0.3)
    assert ci["lo"] == pytest.approx(0.3 - 1.96 * se, abs=0.02) and ci["hi"] == pytest.approx(0.3 + 1.96 * se, abs=0.02)


def test_seeded_and_nan_safe():
    x = [1.0, 2.0, np.nan, 4.0, 8.0, np.inf]
    assert bootstrap_ci(x, seed=3) == bootstrap_ci(x, seed=3)
    assert bootstrap_ci(x)["n"] == 4
    assert bootstrap_ci([]) == {"est": None, "lo": None, "hi": None, "n": 0}
    assert bootstrap_ci([np.nan, np.nan])["est"] is None
    one = bootstrap_ci([2.5])
    assert one["est"] == one["lo"] == one["hi"] == 2.5
    assert fmt_ci(bootstrap_ci([])) == "–" and fmt_ci(one) == "2.500"


def test_pairing_resolves_what_unpaired_intervals_cannot():
    # units share a large common spread (the seed's trajectory); the design adds 2 % to each
    rng = np.random.default_rng(4)
    ref = rng.lognormal(0.0, 0.5, 30)
    design = ref * 1.02 + rng.normal(0.0, 0.002, 30)
    a, b = bootstrap_ci(design), bootstrap_ci(ref)
    assert a["lo"] < b["hi"] and b["lo"] < a["hi"]           # unpaired: the intervals overlap
    d = paired_ci(design, ref)
    assert d["lo"] > 0                                       # paired: the difference is resolved
    r = paired_ratio_ci(design, ref)
    assert r["lo"] <= 1.02 <= r["hi"] or abs(r["est"] - 1.02) < 0.01


def test_paired_drops_units_missing_on_either_side_and_refuses_other_units():
    assert paired_ci([1, np.nan, 3], [0, 1, np.nan])["n"] == 1
    with pytest.raises(ValueError, match="same units"):
        paired_ci([1, 2], [1, 2, 3])
    assert paired_ratio_ci([1, 2], [0, 0])["est"] is None


def test_compare_says_within_beyond_or_cannot_tell():
    rng = np.random.default_rng(5)
    ref = rng.lognormal(0.0, 0.3, 40)
    same = ref * (1 + rng.normal(0, 0.005, 40))
    worse = ref * 1.30
    noisy = ref * (1 + rng.normal(0.04, 0.2, 40))  # a 4 % shift under 20 % of pair noise
    assert compare(same, ref, 0.05)["verdict"] == WITHIN
    c = compare(worse, ref, 0.05)
    assert c["verdict"] == BEYOND and c["significant"] and c["diff"]["lo"] > 0.05
    assert compare(noisy, ref, 0.05)["verdict"] == UNRESOLVED
    # lower is worse (an acceptance rate): a drop of 0.3 absolute is beyond 0.05
    acc = np.full(40, 0.8)
    assert compare(acc - 0.3, acc, 0.05, higher_is_worse=False, relative=False)["verdict"] == BEYOND
    assert compare(acc + 0.3, acc, 0.05, higher_is_worse=False, relative=False)["verdict"] == WITHIN
    assert compare([], [], 0.05)["verdict"] == UNRESOLVED


def test_too_few_pairs_never_show_a_difference():
    # two seeds both 30 % worse: the bootstrap CI of their median excludes 0, a sign test cannot
    ref = np.array([10.0, 12.0])
    c = compare(ref * 1.3, ref, 0.05)
    assert c["diff"]["lo"] > 0.05 and c["verdict"] == UNRESOLVED and not c["significant"]
    r6 = np.linspace(10.0, 15.0, 6)
    assert compare(r6 * 1.3, r6, 0.05)["verdict"] == BEYOND
