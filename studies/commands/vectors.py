"""``visinav vectors emit|check|list``: HDL test vectors of the FPGA stages."""

from __future__ import annotations

import json

NAME = "vectors"
HELP = "emit, check and list HDL test-vector sets"
DESCRIPTION = ("Bit-exact input/output vectors of each FPGA stage, as $readmemh-ready .hex files with a "
               "manifest.json (schema visinav-vectors/1).")


def add_arguments(p):
    sub = p.add_subparsers(dest="vectors_cmd", metavar="ACTION", required=True)
    e = sub.add_parser("emit", help="write a vector set for a stage")
    e.add_argument("stage", metavar="STAGE", help="stage name (see 'visinav vectors list')")
    e.add_argument("--cases", type=int, help="number of seeded random cases")
    e.add_argument("--seed", type=int, help="seed of the random cases")
    e.add_argument("--config", metavar="FILE.toml", help="hardware design (default: the default design)")
    e.add_argument("--inputs", metavar="FILE.npz", help="your own raw inputs, arrays named like the in ports")
    e.add_argument("--out", required=True, metavar="DIR", help="directory of the vector set")
    e.set_defaults(_action=_emit)
    c = sub.add_parser("check", help="re-run the model on a set's inputs and compare every output bit")
    c.add_argument("dir", metavar="DIR")
    c.add_argument("--json", action="store_true", help="print the result as JSON")
    c.set_defaults(_action=_check)
    ls = sub.add_parser("list", help="list the stages and their ports under a design")
    ls.add_argument("--config", metavar="FILE.toml")
    ls.set_defaults(_action=_list)
    g = sub.add_parser("golden", help="verify (default) or regenerate the committed golden sets")
    g.add_argument("--regenerate", action="store_true", help="rewrite them from the current models, on purpose")
    g.add_argument("--only", nargs="+", metavar="NAME", help="just these sets")
    g.set_defaults(_action=_golden)
    r = sub.add_parser("replay", help="replay a vector set through the reference RTL (Icarus Verilog)")
    r.add_argument("dir", metavar="DIR")
    r.set_defaults(_action=_replay)


def run(args):
    return args._action(args)


def _emit(args):
    from hdl_models.config import load_design
    from vectors.emit import emit_vector_set, load_inputs_npz
    from vectors.format import VectorError

    import sys

    design = load_design(args.config)
    inputs = load_inputs_npz(args.inputs) if args.inputs else None
    if inputs is None and (args.cases is None or args.seed is None):
        raise VectorError("emit needs --cases N and --seed S (or --inputs FILE.npz)")
    if inputs is not None and args.seed is not None:
        # the user's inputs are the cases: nothing is drawn, so a seed changes nothing
        print(f"visinav: note: --seed {args.seed} is ignored with --inputs (the cases are the file's)",
              file=sys.stderr)
    path, status = emit_vector_set(args.stage, args.out, cases=args.cases, seed=args.seed, design=design,
                                   inputs=inputs)
    ovf = status.get("overflow", {})
    print(f"wrote {path} (stage {args.stage}" + (f", overflows {ovf}" if any(ovf.values()) else "") + ")")
    return 0


def _check(args):
    from vectors.check import check_vector_set

    res = check_vector_set(args.dir)
    if args.json:
        print(json.dumps({"path": str(res.path), "stage": res.stage, "ok": res.ok, "words": res.words,
                          "mismatches": res.mismatches, "first": res.first}, indent=2))
    else:
        print(res.summary())
    return 0 if res.ok else 1


def _list(args):
    from hdl_models.config import load_design
    from vectors.stages import available, get_stage

    design = load_design(args.config)
    for name in available():
        st = get_stage(name)
        cfg = st.config(design)
        ports = ", ".join(f"{p.dir} {p.name}:{p.fmt}" for p in st.port_specs(cfg))
        print(f"{name:<11} {st.description}\n            {ports}")
    return 0


def _golden(args):
    from vectors import golden

    if args.regenerate:
        for p in golden.regenerate(args.only):
            print(f"regenerated {p}")
        return 0
    results = golden.verify(args.only)
    for name, diff in results.items():
        print(f"{'ok  ' if diff is None else 'FAIL'} {name}" + ("" if diff is None else f": {diff}"))
    bad = sum(d is not None for d in results.values())
    print(f"{len(results) - bad} of {len(results)} golden sets identical")
    return 1 if bad else 0


def _replay(args):
    from vectors.rtl_replay import replay

    res = replay(args.dir)
    for m in res.mismatches:
        print(m)
    print(f"{res.stage}: {res.words} words replayed through the RTL, {res.errors} errors")
    return 0 if res.ok else 1
