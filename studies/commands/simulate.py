"""``visinav simulate``: write a synthetic descent (truth, IMU, scenario, frames) to a directory.

See :mod:`sim.export` for the files. ``--scenario`` takes a preset name (``paper``, ``short``,
``mars``) or a TOML file (``base = "paper"`` plus overrides, e.g. ``[imu] rate_hz = 200.0``).
"""

from __future__ import annotations

import argparse
import time

NAME = "simulate"
HELP = "write a synthetic landing (truth.csv, imu.csv, scenario.json, frames) to --out"
DESCRIPTION = (
    "Simulate the paper's main-parachute descent (or another scenario) in the synthetic world: "
    "truth.csv (one row per IMU sample), imu.csv, scenario.json (planet rate, camera, image times, "
    "map georeference), map.png and K rendered descent frames."
)


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return v


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="paper", help="preset (paper, short, mars) or a TOML file (default paper)")
    p.add_argument("--seed", type=_nonneg_int, default=0, help="seed of every random draw (default 0)")
    p.add_argument("--no-noise", action="store_true", help="ideal IMU (no noise, no biases) and noise-free images")
    p.add_argument("--frames", type=_nonneg_int, default=0, metavar="K",
                   help="render K frames at evenly spread altitudes (default 0)")
    p.add_argument("--imu-rate", type=_positive_float, default=None, metavar="HZ",
                   help="IMU sample rate (default: the scenario's, 50 Hz for the paper)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (written atomically)")


#: bytes held per IMU sample while the files are written (truth and IMU tables, ~30 columns of
#: float64, with the copies that the CSV writer and the state evaluation make)
_BYTES_PER_SAMPLE = 30 * 8 * 4
#: bytes held per rendered frame beyond the image itself (its altitude, its row of frames.csv)
_BYTES_PER_FRAME = 1024


def run(args) -> int:
    import os
    from pathlib import Path

    import sim
    from fixedpoint.limits import check_bytes
    from studies.io import check_replaceable, staged_dir

    t0 = time.perf_counter()
    check_replaceable(args.out)  # a directory of someone else's files is refused before any work
    overrides = {} if args.imu_rate is None else {"imu__rate_hz": args.imu_rate}
    world = sim.load_world(args.scenario, seed=args.seed, **overrides)
    # judged by what the request allocates, before anything is allocated
    samples = (world.trajectory.t_end - world.trajectory.t0) * world.imu.rate_hz
    check_bytes(samples * _BYTES_PER_SAMPLE, f"{samples:.3g} IMU samples ({world.imu.rate_hz:g} Hz)")
    cam = world.camera
    check_bytes(args.frames * (_BYTES_PER_FRAME + 4 * cam.width * cam.height), f"--frames {args.frames}")
    out = Path(args.out)
    # the output-directory helper owns the replacement and the cleanup on a signal; the
    # simulator writes into the staging directory, whose content then moves up into place
    with staged_dir(out) as stage:
        sim.write_simulation(world, stage / "sim", noise=not args.no_noise, frames=args.frames)
        for name in os.listdir(stage / "sim"):
            os.rename(stage / "sim" / name, stage / name)
        os.rmdir(stage / "sim")
    n = len(world.image_schedule)
    print(f"simulate: scenario {world.config.name}, seed {world.seed}, {world.trajectory.t_end - world.trajectory.t0:.0f} s "
          f"at {world.imu.rate_hz:g} Hz, {n} image events, {args.frames} frames -> {out} "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0
