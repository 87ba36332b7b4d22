"""Emit a vector set for a stage: seeded random cases or the user's own inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hdl_models.config import FrontendConfig

from .format import VectorError, write_vector_set
from .stages import get_stage

MAX_CASES = 1 << 20


def load_inputs_npz(path: str | Path) -> dict:
    """Arrays of an ``.npz`` file by name, validated.

    The file must be a plain file holding a zip archive of ``.npy`` arrays (no pickles): an
    empty, truncated or corrupt archive, a lone ``.npy``, or a member that is not an integer
    array of at most 8 axes is refused. Each member's size is read from its header and judged
    by :func:`fixedpoint.limits.check_bytes` before it is loaded.

    Raises
    ------
    VectorError
        naming the file and the defect.
    """
    import zipfile

    from fixedpoint.limits import check_bytes

    from fixedpoint.files import plain_file

    p = Path(path)
    st = plain_file(p, "inputs file (.npz)", VectorError)
    if st.st_size == 0:
        raise VectorError(f"{p}: empty file, not an .npz archive")
    with open(p, "rb") as fh:
        head = fh.read(6)
    if head.startswith(b"\x93NUMPY"):
        raise VectorError(f"{p}: a single .npy array, not an .npz archive (save with numpy.savez(file, x=...))")
    if not head.startswith(b"PK"):
        raise VectorError(f"{p}: not an .npz archive (no zip signature)")
    out, total = {}, 0
    try:
        with zipfile.ZipFile(p) as zf:
            names = zf.namelist()
            if not names:
                raise VectorError(f"{p}: the .npz archive holds no arrays")
            for member in names:
                if not member.endswith(".npy"):
                    raise VectorError(f"{p}: member {member[:60]!r} is not an .npy array")
                with zf.open(member) as fh:
                    version = np.lib.format.read_magic(fh)
                    shape, _, dtype = (np.lib.format.read_array_header_1_0(fh) if version == (1, 0)
                                       else np.lib.format.read_array_header_2_0(fh))
                name = member[:-4]
                if dtype.hasobject or dtype.kind not in "iub":
                    raise VectorError(f"{p}: array {name} has dtype {dtype}; inputs are raw integers")
                if len(shape) > 8:
                    raise VectorError(f"{p}: array {name} has {len(shape)} axes, more than any port's")
                n = 1
                for d in shape:
                    n *= int(d)
                total += n * 8  # loaded, then held as int64
            check_bytes(3 * total, f"the inputs of {p}")
            with np.load(p, allow_pickle=False) as z:
                for k in z.files:
                    out[k] = z[k]
    except VectorError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, OSError, KeyError,
            NotImplementedError) as exc:
        msg = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise VectorError(f"{p}: not a readable .npz file (truncated or corrupt: {msg})") from None
    return out


def _check_size(stage, cfg, cases: int) -> None:
    """Refuse ``cases`` cases whose words would not fit in memory, before any is generated: one
    case is generated (and, for a request that is not small, run) to count its words: inputs,
    outputs and their ``.hex`` text."""
    from fixedpoint.limits import budget_bytes, check_bytes

    per_word = 8 + 13 + 8  # int64 arrays of every port, the hex text (up to 13 bytes a word), a copy
    one = stage.validate_inputs(cfg, stage.random_inputs(cfg, 1, np.random.default_rng(0)))
    words = sum(int(np.size(a)) for a in one.values())
    if cases * words * per_word * 64 > budget_bytes():
        # outputs can be many times the inputs (spectra, sums): count them on one case
        outs, _ = stage.run(cfg, one)
        words += sum(int(np.size(a)) for a in outs.values())
    check_bytes(cases * words * per_word, f"--cases {cases} of {stage.name} ({words} words a case)")


def emit_vector_set(stage_name: str, out: str | Path, *, cases: int | None = None, seed: int | None = None,
                    design: FrontendConfig | None = None, inputs: dict | None = None):
    """Run stage ``stage_name`` of ``design`` on inputs and write the vector set to ``out``.

    Either ``cases`` and ``seed`` (seeded random cases) or ``inputs`` (raw arrays by in-port
    name; ``cases`` then must be None or equal to their case count) give the inputs.
    Returns (path, status of the model run).
    """
    stage = get_stage(stage_name)
    design = design or FrontendConfig()
    cfg = stage.config(design)
    if inputs is None:
        if cases is None or seed is None:
            raise VectorError("emit needs --cases and --seed, or --inputs")
        if isinstance(cases, bool) or not isinstance(cases, (int, np.integer)) or not 1 <= cases <= MAX_CASES:
            raise VectorError(f"--cases must be an integer in 1..{MAX_CASES}, got {cases!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise VectorError(f"--seed must be a non-negative integer, got {seed!r}")
        _check_size(stage, cfg, int(cases))
        raw_inputs = stage.random_inputs(cfg, int(cases), np.random.default_rng(int(seed)))
        raw_inputs = stage.validate_inputs(cfg, raw_inputs)
    else:
        raw_inputs = stage.validate_inputs(cfg, inputs)
        n = next(iter(raw_inputs.values())).shape[0]
        if cases is not None and cases != n:
            raise VectorError(f"--cases {cases} disagrees with the {n} cases in the inputs")
    outputs, status = stage.run(cfg, raw_inputs)
    arrays = {**raw_inputs, **outputs}
    path = write_vector_set(out, stage.name, stage.ports(cfg, arrays), seed=seed if inputs is None else None,
                            config=stage.config_to_dict(cfg),
                            extra={"status": status, "inputs": "seeded random" if inputs is None else "user"})
    return path, status
