"""The registry's stages that bring their own benchmark (``StageSpec.bench``), each beside the
float tool a user would use instead, measured alternately in the same run."""

from __future__ import annotations

try:
    from benchmarks.common import best_time, markdown_table, row
except ImportError:  # run as a script from benchmarks/
    from common import best_time, markdown_table, row


def run(quick: bool = False) -> list[dict]:
    from hdl_models import stages

    repeat = 3 if quick else 7
    rows = []
    for spec in stages.specs():
        if not spec.bench:
            continue
        for case in stages.resolve(spec.bench)(quick):
            case["ours"]()
            case["peer_fn"]()          # both warm (numba compiled, caches filled)
            a = b = float("inf")
            for _ in range(repeat):
                a = min(a, best_time(case["ours"], 1))
                b = min(b, best_time(case["peer_fn"], 1))
            rows.append(row(case["name"], a, "s", case["peer"], b, target=case.get("target"), note=case.get("note", "")))
    return rows


if __name__ == "__main__":
    import sys

    print(markdown_table(run(quick="--quick" in sys.argv)))
