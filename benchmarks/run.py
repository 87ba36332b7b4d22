"""Run every benchmark, print one table, write JSON, and optionally refresh the README's table.

    python benchmarks/run.py [--quick] [--only NAME[,NAME]] [--update-readme]

Each ``benchmarks/bench_*.py`` module exposes ``run(quick) -> rows``; each row sets our figure
beside its float/reference peer measured in the same run (see ``benchmarks/common.py``).
Results go to ``benchmarks/results/latest.json``. Benchmarks time; tests never do.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks.common import STEADY_ALLOCATOR, markdown_table  # noqa: E402

BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"


def discover():
    return sorted(p.stem[len("bench_"):] for p in HERE.glob("bench_*.py"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (a smoke run)")
    ap.add_argument("--only", help="comma-separated benchmark names: " + ", ".join(discover()))
    ap.add_argument("--update-readme", action="store_true", help="replace the table in README.md")
    ap.add_argument("--from-json", action="store_true",
                    help="do not run: put the table of results/latest.json into README.md")
    args = ap.parse_args(argv)
    load_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else None  # timings depend on it
    if args.from_json:
        data = json.loads((HERE / "results" / "latest.json").read_text())
        groups = list(dict.fromkeys(r["group"] for r in data["rows"]))
        _update_readme(data["rows"], groups, data["meta"])
        return 0
    names = args.only.split(",") if args.only else discover()
    unknown = sorted(set(names) - set(discover()))
    if unknown:
        print(f"run.py: error: unknown benchmark(s) {', '.join(unknown)} (known: {', '.join(discover())})",
              file=sys.stderr)
        return 2
    all_rows = []
    for name in names:
        t0 = time.perf_counter()
        mod = importlib.import_module(f"benchmarks.bench_{name}")
        rows = mod.run(quick=args.quick)
        for r in rows:
            r["group"] = name
        all_rows += rows
        print(f"## {name} ({time.perf_counter() - t0:.1f} s)\n{markdown_table(rows)}\n", flush=True)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    meta = {"machine": platform.machine(), "cpus": os.cpu_count(), "python": platform.python_version(),
            "quick": args.quick, "date": time.strftime("%Y-%m-%d"), "loadavg_start": load_start,
            "steady_allocator": STEADY_ALLOCATOR}
    fd, tmp = tempfile.mkstemp(dir=out, suffix=".json")
    with os.fdopen(fd, "w") as fh:
        json.dump({"meta": meta, "rows": all_rows}, fh, indent=2, default=str)
    os.replace(tmp, out / "latest.json")
    if args.update_readme:
        _update_readme(all_rows, names, meta)
    return 0


def _update_readme(all_rows, names, meta):
    readme = HERE.parent / "README.md"
    text = readme.read_text()
    if BEGIN in text and END in text:
        table = "\n\n".join(f"**{g}**\n\n" + markdown_table([r for r in all_rows if r["group"] == g])
                            for g in names)
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        load = meta.get("loadavg_start")
        busy = ("; measured while other jobs shared the cores" if load is None or load > 0.5 * (meta["cpus"] or 1)
                else "")
        stamp = (f"_{meta['date']}, {meta['cpus']} cores, Python {meta['python']}"
                 f"{', quick sizes' if meta.get('quick') else ''}"
                 f"{f'; 1-min load average {load:.2f} at the start' if load is not None else ''}{busy}"
                 f"{'; glibc malloc thresholds fixed (studies/allocator.py)' if meta.get('steady_allocator') else ''}_\n\n")
        readme.write_text(head + BEGIN + "\n" + stamp + table + "\n" + END + tail)
        print("README.md table updated")


if __name__ == "__main__":
    sys.exit(main())
