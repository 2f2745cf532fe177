"""The command line's JSON, proved unchanged: ``--json`` of plan, simulate and run on the
thesis scenarios against golden files recorded before the code was restructured.

Every key (in order), string, flag and integer (step counts, iterations, ticks) must be
the same; every float within ``ATOL + RTOL·|golden|``, a tolerance derived in
``tests/data/golden/README.md``: numpy and OpenBLAS dispatch to other SIMD kernels on
another CPU (AVX-512 or not), whose sums round in another order, so the last bits differ
between machines and bit-for-bit equality is kept for what runs on one machine (run ==
simulate, compose == simulate: tests/test_distributed.py, tests/test_compose.py). Only
what measures this machine (wall times, the kernel's load time, message counts and
latencies of the transport) is compared by its shape, and the output paths by name.
Regenerate deliberately with ``RENDEZVOUS_REGEN_GOLDEN=1 pytest tests/test_golden.py``
and say why in the commit.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

from coordinator.cli import main

GOLDEN = Path(__file__).parent / "data" / "golden"

# (golden name, argv after the command; the run ones also get a fresh pair id)
CASES = [
    ("plan-offline", ["plan", "--json"]),
    ("plan-offline-adaptive", ["plan", "--termination", "adaptive", "--json"]),
    ("plan-lagrange", ["plan", "--scenario", "thesis-lagrange", "--json"]),
    ("simulate-offline", ["simulate", "offline", "--no-plots", "--json"]),
    (
        "simulate-offline-law4-diff",
        ["simulate", "offline", "--arm-law", "joint-tracking", "--base", "diff-drive"],
    ),
    ("simulate-offline-car", ["simulate", "offline", "--base", "car", "--set", "sim.duration=40"]),
    ("simulate-online-thesis", ["simulate", "online", "--no-plots", "--json"]),
    ("simulate-online-improved", ["simulate", "online", "--variant", "improved"]),
    (
        "simulate-online-kf-faults",
        [
            "simulate",
            "online",
            "--variant",
            "improved",
            "--delay-ms",
            "200",
            "--drop",
            "0.3",
            "--estimator",
            "kf",
        ],
    ),
    (
        "simulate-online-decentralized",
        [
            "simulate",
            "online",
            "--variant",
            "improved",
            "--mode",
            "decentralized",
            "--delay-ms",
            "100",
            "--drop",
            "0.2",
            "--duplicate",
            "0.1",
            "--reorder",
            "0.1",
        ],
    ),
    (
        "simulate-offline-decentralized",
        ["simulate", "offline", "--mode", "decentralized", "--drop", "0.5", "--burst", "3"],
    ),
    ("run-offline", ["run", "offline"]),
    ("run-online-improved", ["run", "online", "--variant", "improved"]),
    (
        "run-online-decentralized",
        ["run", "online", "--variant", "improved", "--mode", "decentralized", "--delay-ms", "50"],
    ),
]

# floats are compared within |got − golden| ≤ ATOL + RTOL·|golden| (tests/data/golden/README.md
# derives these from the computation); everything else exactly
RTOL = 1e-9
ATOL = 1e-9

# measured on this machine, compared by shape only
VOLATILE = {"elapsed_s", "kernel_load_s", "startup_s", "run_s", "ticks_per_s"}
SHAPE_ONLY = {"transport"}


def _shape(x):
    if isinstance(x, dict):
        return {k: _shape(v) for k, v in x.items()}
    if isinstance(x, list):
        return "<list>"
    return f"<{type(x).__name__}>" if x is not None else None


def normalise(d, out_dir: str | None = None):
    """What must stay identical: machine measurements become their type, paths their
    file name."""
    if isinstance(d, dict):
        res = {}
        for k, v in d.items():
            if k in VOLATILE:
                res[k] = f"<{type(v).__name__}>"
            elif k in SHAPE_ONLY:
                res[k] = {r: _shape(s) for r, s in v.items()} if isinstance(v, dict) else v
            elif k == "files":
                res[k] = {name: Path(p).name for name, p in v.items()}
            elif k == "scenario" and isinstance(v, str) and out_dir and v.startswith(out_dir):
                res[k] = Path(v).name
            else:
                res[k] = normalise(v, out_dir)
        return res
    if isinstance(d, list):
        return [normalise(v, out_dir) for v in d]
    return d


def _close(a: float, b: float) -> bool:
    return a == b or (math.isfinite(a) and math.isfinite(b) and abs(a - b) <= ATOL + RTOL * abs(b))


def _ordered(a, b, where="$", seen=None):
    """Equal with the same key order, naming the first difference: keys, strings, bools,
    integers and None exactly, floats within the tolerance above (``seen`` collects each
    float's deviation for the report)."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            _ordered(a[k], b[k], f"{where}.{k}", seen)
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), f"{where}: length {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _ordered(x, y, f"{where}[{i}]", seen)
    elif isinstance(a, float) and isinstance(b, float):
        if seen is not None and a != b:
            seen.append((where, a, b))
        assert _close(a, b), (
            f"{where}: {a!r} != {b!r} (|Δ| {abs(a - b):.3g} > {ATOL:g} + {RTOL:g}·|golden|)"
        )
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


@pytest.mark.parametrize("name,argv", CASES, ids=[c[0] for c in CASES])
def test_json_equals_the_golden_file(name, argv, tmp_path, capsys):
    argv = list(argv)
    if argv[0] in ("simulate", "run"):
        argv += ["--out", str(tmp_path / "out")]
        if "--json" not in argv:
            argv += ["--no-plots", "--json"]
    if argv[0] == "run":
        argv += ["--pair", f"golden-{name}-{os.getpid()}"]
    code = main(argv)
    out, _err = capsys.readouterr()
    got = {"exit_code": code, "json": normalise(json.loads(out), str(tmp_path))}
    if got["json"].get("distributed"):
        got["json"]["distributed"]["pair"] = "<pair>"
    path = GOLDEN / f"{name}.json"
    if os.environ.get("RENDEZVOUS_REGEN_GOLDEN"):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(got, indent=1) + "\n")
    want = json.loads(path.read_text())
    seen: list = []
    try:
        _ordered(got, want, seen=seen)
    finally:
        report = os.environ.get("RENDEZVOUS_GOLDEN_REPORT")
        if report:  # every float that differs, for measuring the tolerance's margin
            with open(report, "a") as f:
                for where, a, b in seen:
                    f.write(json.dumps([name, where, a, b]) + "\n")
