"""estimator.consistency.chi2_ppf is scipy.stats.chi2.ppf bit for bit (the filter's χ² gates and
the NEES bands use it so that a landing does not import scipy.stats)."""

import numpy as np
import pytest
import scipy.stats

from estimator.consistency import chi2_ppf, nees_band


def test_chi2_ppf_equals_scipy_stats_bit_for_bit():
    qs = np.r_[np.linspace(1e-6, 1 - 1e-6, 301), 0.025, 0.05, 0.9, 0.95, 0.975, 0.99, 0.995, 0.999, 0.9999]
    for dof in list(range(1, 200)) + [250, 500, 1000, 3000, 60000]:
        got = np.array([chi2_ppf(q, dof) for q in qs])
        assert np.array_equal(got, scipy.stats.chi2.ppf(qs, dof)), dof


@pytest.mark.parametrize("q", [0.0, 1.0, -0.1, 1.5, float("nan")])
def test_chi2_ppf_edges_are_scipy_stats(q):
    np.testing.assert_equal(chi2_ppf(q, 3), float(scipy.stats.chi2.ppf(q, 3)))


def test_nees_band_as_documented():
    lo, hi = nees_band(3, 20)
    assert abs(lo - 2.02) < 0.01 and abs(hi - 4.17) < 0.01
