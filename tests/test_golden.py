"""The command line's JSON, proved unchanged: ``--json`` of plan, simulate and run on the
thesis scenarios against golden files recorded before the code was restructured.

Every key (in order) and every number must be the same to the last bit; only what
measures this machine (wall times, the kernel's load time, message counts and
latencies of the transport) is compared by its shape, and the output paths by name.
Regenerate deliberately with ``RENDEZVOUS_REGEN_GOLDEN=1 pytest tests/test_golden.py``
and say why in the commit.
"""

from __future__ import annotations

import json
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


def _ordered(a, b, where="$"):
    """Equal with the same key order, naming the first difference."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            _ordered(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), f"{where}: length {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _ordered(x, y, f"{where}[{i}]")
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
    _ordered(got, want)
