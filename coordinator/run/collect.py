"""``rendezvous collect``: an autonomous pair's two records (:mod:`common.io.agent_record`)
merged into the usual run: the same :class:`~common.sim.recorder.Recorder` the coordinator
fills, row by row from the two robots' own states — under the sim clock the very
trajectory ``simulate --mode decentralized`` gives, bit for bit.

Tick ``i``'s row holds both robots' states of tick ``i``; its commands are what the two
robots say they applied during it (in their states of tick ``i + 1``), as a decentralized
coordinator records them. Under the wall clock each robot counts its ticks from the
agreed start on its own clock, so row ``i`` is both at ``start + i dt`` as each host
sees it; how the two clocks related is said (the handshake's measure, and the spread of
the two stamps of each tick).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from common.core.errors import ConfigError
from common.core.stats import percentiles
from common.net.messages import ArmState, BaseState, DecodeError, decode

__all__ = ["collect"]


def _pick(arm_dir: Path, base_dir: Path, session: str | None):
    from common.io.agent_record import read_session, sessions

    arm, base = sessions(arm_dir), sessions(base_dir)
    common = sorted(set(arm) & set(base))
    if session is not None:
        if session not in common:
            raise ConfigError(
                f"session {session}: not recorded by both (arm: {', '.join(arm) or 'none'}; "
                f"base: {', '.join(base) or 'none'})"
            )
        common = [session]
    if not common:
        raise ConfigError(
            f"{arm_dir} and {base_dir} share no session (arm: {', '.join(arm) or 'none'}; "
            f"base: {', '.join(base) or 'none'}): are they the two agents of one pair?"
        )
    newest = max(common, key=lambda e: _started(arm[e]))  # the newest, by when it started
    a, b = read_session(arm[newest]), read_session(base[newest])
    for rec, role in ((a, "arm"), (b, "base")):
        if rec["meta"]["role"] != role:
            raise ConfigError(f"the {role}'s folder holds the {rec['meta']['role']}'s record")
    if a["meta"].get("description") != b["meta"].get("description"):
        raise ConfigError("the two records describe different runs: not one pair's session")
    return a, b, len(common)


def _started(folder: Path) -> int:
    """When a session began (its ``meta.json`` alone, not its frames)."""
    import json

    try:
        return int(json.loads((folder / "meta.json").read_text()).get("started_ns", 0))
    except (OSError, ValueError, TypeError, AttributeError):
        return 0


def _by_tick(frames: list, cls, nq: int) -> dict:
    """The first valid state of each tick (a re-sent state says the same)."""
    out: dict = {}
    for t_ns, payload in frames:
        try:
            m = decode(payload, cls, nq=nq)
        except DecodeError:
            continue
        out.setdefault(m.tick, (m, t_ns))
    return out


def _rows(st, arm: dict, base: dict, clock: str):
    """The trajectory from the two robots' states, and the ticks both recorded. Under the
    sim clock every tick has both states, up to where a record ends. Under the wall clock
    a robot that stalled (frozen, its set-up late) dropped the ticks whose time passed:
    its row then holds its newest state before, as a coordinator records the newest it
    has; the trajectory ends where either record does."""
    from common.control.controllers import Command, OnlineController
    from common.sim.recorder import Recorder

    rec = Recorder(st)
    n = rec.n
    ts_prev = None
    rows = 0
    newest: dict = {}
    last = min(max(arm, default=-1), max(base, default=-1))
    for i in range(min(n, last) + 1):
        for role, got in (("arm", arm), ("base", base)):
            if i in got:
                newest[role] = got[i][0]
            elif clock == "sim" or role not in newest:
                newest.pop(role, None)
        if len(newest) < 2:
            break
        a, b = newest["arm"], newest["base"]
        q = np.array(a.q)
        if ts_prev is not None:  # what the robots applied during tick i - 1
            rec.applied(i - 1, np.array(a.qdot), b.u)
            rec.command(i - 1, Command(np.array(a.qdot), b.u, b.phase), ts_prev)
        ts_prev = rec.state(i, q, b.pose)
        rows = i + 1
    ctl = st.controller
    if isinstance(ctl, OnlineController):  # the base's switching instant, as it reported
        sw = np.flatnonzero(rec.T.phase[:rows] == 2)
        ctl.t_switch = float(sw[0] * ctl.dt) if sw.size else None
    return rec.trajectory(), rows


def _clocks(a: dict, arm: dict, base: dict) -> dict:
    """How the two hosts' clocks related: measured at the handshake (the base's clock
    against the arm's over the challenge's round trip), and the base's stamp of each
    tick's state less the arm's."""
    both = sorted(set(arm) & set(base))
    diffs = [(base[i][0].stamp - arm[i][0].stamp) * 1e-9 for i in both]
    out = {"stamp_difference_s": percentiles(diffs, (50, 99)) if diffs else None}
    hs = (a["meta"].get("start") or {}).get("clock")
    if hs:
        out["handshake"] = hs
    return out


def collect(arm_dir: Path, base_dir: Path, session: str | None = None):
    """Merge an autonomous pair's records of one session (the newest both recorded, or
    ``session``). Returns ``(set-up, trajectory, summary)``; the summary has ``failure``
    set when the session did not complete (its trajectory then stops where the two
    records do)."""
    from common.assembly.setup import RunSpec, setup
    from common.config.scenario import scenario_from_dict
    from common.sim.summary import summarize

    t0 = time.perf_counter()
    a, b, n_sessions = _pick(Path(arm_dir), Path(base_dir), session)
    meta = a["meta"]
    sc = scenario_from_dict(meta["scenario"], meta.get("source", str(arm_dir)))
    try:
        spec = RunSpec(**meta["spec"])
    except (KeyError, TypeError):
        raise ConfigError(f"{arm_dir}: the record does not say what the run was") from None
    st = setup(sc, spec)
    arm = _by_tick(a["states"], ArmState, st.arm.nq)
    base = _by_tick(b["states"], BaseState, len(st.base.command))
    T, rows = _rows(st, arm, base, meta.get("clock", "sim"))
    if rows == 0:
        raise ConfigError("the two records hold no tick in common: nothing to collect")
    summary = summarize(st, T, time.perf_counter() - t0)
    outcomes = {r: (x["meta"].get("outcome") or {}) for r, x in (("arm", a), ("base", b))}
    summary.distributed = {
        "mode": "autonomous",
        "clock": meta.get("clock"),
        "pair": meta.get("pair"),
        "session": meta.get("epoch"),
        "sessions_recorded": n_sessions,
        "start": meta.get("start"),
        "clocks": _clocks(a, arm, base),
        "outcomes": {r: _brief(o) for r, o in outcomes.items()},
    }
    stats = {r: o.get("stats") or {} for r, o in outcomes.items()}
    summary.transport = {"agents": stats}
    _network(summary, st, stats)
    why = _incomplete(outcomes, rows, st.controller.n_steps)
    if why is not None:
        summary.fail({"reason": why, "tick": rows - 1})
    return st, T, summary


def _brief(outcome: dict) -> dict:
    return {k: outcome.get(k) for k in ("completed", "reason", "ticks", "record_errors")}


def _network(summary, st, stats: dict) -> None:
    """The links as each robot's half saw them, and the route the base followed."""
    from common.sim.summary import physics_report

    links: dict = {}
    camera: dict = {}
    for role in ("arm", "base"):
        network = dict((stats.get(role) or {}).get("network") or {})
        if role == "base":
            summary.route = network.pop("route", None)
        if "camera" in network:
            camera = {"camera": network.pop("camera")}
            summary.camera_frames = [tuple(f) for f in network.pop("camera_frames", [])]
        links.update({f"{role}:{k}": v for k, v in network.items()})
    summary.network = {**st.network.to_dict(), "links": links, **camera, "watchdog_trips": sum(
        (stats.get(r) or {}).get("watchdog_trips", 0) for r in ("arm", "base"))}  # fmt: skip
    summary.physics = physics_report(*((stats.get(r) or {}).get("physics") or {}
                                       for r in ("arm", "base")))  # fmt: skip


def _incomplete(outcomes: dict, rows: int, n: int) -> str | None:
    for role, o in outcomes.items():
        if not o:
            return f"the {role}'s record has no outcome: its process ended without closing it"
        if not o.get("completed"):
            return f"the {role} ended its session: {o.get('reason')}"
    if rows < n + 1:
        return f"the records hold {rows} of the run's {n + 1} ticks"
    return None
