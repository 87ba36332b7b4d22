"""A landing against a map product with errors: the filter told of them (Schmidt consider blocks,
studies.descend map_errors="consider") stays near-consistent where the filter that takes the
landmarks as exact is overconfident by orders of magnitude."""

import pytest

from fixedpoint.errors import ConfigError
from studies.descend import DescendConfig, run_descent

REAL_SHORT = {"map_product__scale": 1.0}  # the last 120 s of the paper against the DOQ/SRTM-class map


@pytest.fixture(scope="module")
def landings():
    return {me: run_descent("short", "oracle", seed=1, cfg=DescendConfig(map_errors=me),
                            scenario_overrides=REAL_SHORT)["results"] for me in ("consider", "ignore")}


def test_the_filter_that_knows_map_errors_is_far_more_consistent(landings):
    c, i = landings["consider"]["nees"], landings["ignore"]["nees"]
    assert i["position"] > 300.0                 # overconfident: it averages the map's errors away
    assert c["position"] < 10.0 and c["velocity"] < 20.0
    assert c["position"] < i["position"] / 50.0
    assert landings["consider"]["config"]["map_errors"] == "consider"


def test_touchdown_error_is_the_map_products_not_the_pristine_maps(landings):
    td = {p["name"]: p for p in landings["consider"]["phases"]}["touchdown"]
    assert 1.0 < td["pos_err"] < 40.0            # metres: the map's registration (DOQ 4.7 m/axis, SRTM)


def test_a_pristine_map_gets_no_consider_blocks():
    r = run_descent("short", "oracle", seed=0)["results"]
    assert r["config"]["map_errors"] == "none"


def test_unknown_map_errors_mode_is_refused():
    with pytest.raises(ConfigError, match="map_errors"):
        DescendConfig(map_errors="estimate")
