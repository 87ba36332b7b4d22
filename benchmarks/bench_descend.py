"""Wall time of one whole oracle descent (paper scenario) against its 376 s of flight.

The world (terrain maps, trajectory) is built first and timed on its own; the descent row is the
filter + oracle front end + recording, on one core (BLAS single-threaded inside the filter).
Target: 100x faster than real time.
"""

from __future__ import annotations

import time

try:
    from benchmarks.common import markdown_table, row
except ImportError:  # run as a script from benchmarks/
    from common import markdown_table, row


def run(quick: bool = False) -> list[dict]:
    import sim
    from studies.descend import run_descent

    scenario = "short" if quick else "paper"
    t0 = time.perf_counter()
    world = sim.load_world(scenario, seed=0)
    world.terrain, world.fine_map  # noqa: B018 - build the maps now, not inside the timed run
    t_world = time.perf_counter() - t0
    run_descent(scenario, "oracle", seed=0, world=world)  # warm the numba caches
    # the timed descent on a world of its own, as a command's (its maps from the disk cache):
    # nothing the warm-up computed carries over (the truth fields keep the values of the
    # points they were asked for, sim.mapping.GaussianField)
    world = sim.load_world(scenario, seed=0)
    world.terrain, world.fine_map  # noqa: B018
    t0 = time.perf_counter()
    out = run_descent(scenario, "oracle", seed=0, world=world)
    t_run = time.perf_counter() - t0
    res = out["results"]
    flight = res["flight_time_s"]
    t0 = time.perf_counter()
    run_descent(scenario, "none", seed=0, world=world)
    t_imu = time.perf_counter() - t0
    n_img = res["counts"]["images"]
    return [
        row(f"oracle descent ({scenario}, {n_img} images)", t_run, "s", "real time (flight)", flight,
            target="≤ 0.01× (100× faster)", note=f"{flight / t_run:.0f}× faster than real time"),
        row(f"IMU-only descent ({scenario})", t_imu, "s", "real time (flight)", flight,
            note=f"{flight / t_imu:.0f}× faster than real time"),
        row(f"world build ({scenario}: maps, trajectory)", t_world, "s", note="once per seed"),
    ]


if __name__ == "__main__":
    import sys

    print(markdown_table(run(quick="--quick" in sys.argv)))
