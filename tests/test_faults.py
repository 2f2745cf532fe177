"""Fault model statistics match their settings (seeded)."""

import itertools

import numpy as np
import pytest

from common.core.errors import ConfigError
from common.net.faults import FaultSpec, FaultyLink, link_seed


def run(spec, n=20000, seed=1, dt=0.01):
    link = FaultyLink(spec, seed)
    got = []
    for k in range(n):
        link.offer(k, k * dt)
        got += [(m, k * dt) for m in link.ready(k * dt)]
    got += [(m, np.inf) for m in link.ready(1e9)]
    return link, got


def test_no_faults_delivers_everything_at_once():
    _, got = run(FaultSpec(), n=100)
    assert [m for m, _ in got] == list(range(100))
    assert all(t == m * 0.01 for m, t in got)


@pytest.mark.parametrize("p", [0.1, 0.3, 0.6])
def test_bernoulli_drop_rate(p):
    link, _ = run(FaultSpec(drop=p))
    rate = link.stats.dropped / link.stats.offered
    assert rate == pytest.approx(p, abs=4 * np.sqrt(p * (1 - p) / 20000))


@pytest.mark.parametrize(("p", "burst"), [(0.3, 5.0), (0.1, 10.0)])
def test_gilbert_elliott_rate_and_burst_length(p, burst):
    link = FaultyLink(FaultSpec(drop=p, burst=burst), 7)
    lost = []
    for k in range(100000):
        before = link.stats.dropped
        link.offer(k, 0.0)
        lost.append(link.stats.dropped > before)
    lost = np.array(lost)
    assert lost.mean() == pytest.approx(p, rel=0.1)
    # mean length of runs of consecutive losses
    edges = np.diff(np.concatenate(([0], lost.astype(int), [0])))
    runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    assert runs.mean() == pytest.approx(burst, rel=0.15)


def test_delay_and_jitter_distribution():
    link, got = run(FaultSpec(delay=0.2, jitter=0.05))
    d = np.array(link.stats.delays)
    assert d.min() >= 0.15 - 1e-12 and d.max() <= 0.25 + 1e-12
    assert d.mean() == pytest.approx(0.2, abs=0.002)
    assert d.std() == pytest.approx(0.1 / np.sqrt(12), rel=0.05)  # uniform on ±jitter
    # every message is released at the first tick after its delivery time
    for m, t in got[:1000]:
        assert t >= m * 0.01 + 0.15 - 1e-9


def test_duplicates_and_reordering():
    link, got = run(FaultSpec(duplicate=0.2, reorder=0.1, reorder_delay=0.05))
    msgs = [m for m, _ in got]
    assert len(msgs) - 20000 == link.stats.duplicated
    assert link.stats.duplicated / 20000 == pytest.approx(0.2, abs=0.02)
    inversions = sum(1 for a, b in itertools.pairwise(msgs) if b < a)
    assert inversions > 0.05 * 20000


def test_seeded_and_distinct_per_link():
    a = run(FaultSpec(drop=0.3, jitter=0.01), seed=5)[1]
    b = run(FaultSpec(drop=0.3, jitter=0.01), seed=5)[1]
    assert a == b
    assert link_seed(1, "arm_state") != link_seed(1, "base_state") != link_seed(2, "base_state")


@pytest.mark.parametrize(
    "kw",
    [{"delay": -1}, {"drop": 1.5}, {"burst": 0.5}, {"duplicate": -0.1}, {"drop": 1.0, "burst": 3}],
)
def test_bad_fault_settings(kw):
    with pytest.raises(ConfigError):
        FaultSpec(**kw)
