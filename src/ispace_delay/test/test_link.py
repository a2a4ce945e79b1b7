"""The impairment model on 10 000 seeded messages: statistics against the analytic values."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from ispace_delay.link import Link, LinkConfig, LinkConfigError, distribution_value, load_trace

N = 10_000
PERIOD = 0.01  # [s] between sends


def run(config: LinkConfig, seed: int = 7, n: int = N, size: int = 100) -> list:
    link = Link(config, seed)
    return [link.send(i * PERIOD, size) for i in range(n)]


def delays(verdicts: list) -> np.ndarray:
    return np.array([v.releases[0] - i * PERIOD for i, v in enumerate(verdicts) if v.releases])


def quantile_moments(name: str) -> tuple[float, float]:
    """Mean and std of the unit jitter, by integrating the closed form over u."""
    u = (np.arange(200_000) + 0.5) / 200_000
    x = np.array([distribution_value(name, float(q)) for q in u[::10]])
    return float(x.mean()), float(x.std())


def test_fixed_delay_is_exact() -> None:
    d = delays(run(LinkConfig(delay=0.3)))
    assert len(d) == N
    np.testing.assert_allclose(d, 0.3, atol=1e-9)


@pytest.mark.parametrize('name', ['uniform', 'normal', 'pareto', 'paretonormal'])
def test_jitter_mean_within_2_percent(name: str) -> None:
    d = delays(run(LinkConfig(delay=0.3, jitter=0.05, distribution=name)))
    assert abs(d.mean() - 0.3) < 0.02 * 0.3


def test_uniform_spread() -> None:
    d = delays(run(LinkConfig(delay=0.3, jitter=0.05, distribution='uniform')))
    assert 0.25 <= d.min() < 0.251 and 0.349 < d.max() < 0.35
    assert d.std() == pytest.approx(0.05 / math.sqrt(3), rel=0.03)


def test_normal_spread() -> None:
    d = delays(run(LinkConfig(delay=0.3, jitter=0.05, distribution='normal')))
    assert d.std() == pytest.approx(0.05, rel=0.03)
    assert np.median(d) == pytest.approx(0.3, abs=0.002)
    assert d.min() >= 0.3 - 4 * 0.05 and d.max() <= 0.3 + 4 * 0.05  # netem's table clip


@pytest.mark.parametrize('name, median', [('pareto', -0.32), ('paretonormal', -0.24)])
def test_pareto_spread(name: str, median: float) -> None:
    d = delays(run(LinkConfig(delay=0.3, jitter=0.05, distribution=name)))
    mean, std = quantile_moments(name)
    x = (d - 0.3) / 0.05
    assert x.std() == pytest.approx(std, rel=0.05)
    assert x.mean() == pytest.approx(mean, abs=0.03)
    assert np.median(x) == pytest.approx(median, abs=0.03)  # skewed: median below the mean
    if name == 'pareto':
        assert x.min() >= -2 / 3 - 1e-9 and x.max() <= 4.0


def test_delay_correlation_follows_netem() -> None:
    rho = 0.6
    d = delays(run(LinkConfig(delay=0.3, jitter=0.05, correlation=rho)))
    lag1 = np.corrcoef(d[:-1], d[1:])[0, 1]
    assert lag1 == pytest.approx(rho, abs=0.03)
    # netem's recurrence narrows the spread by sqrt((1 - rho) / (1 + rho))
    expected = 0.05 / math.sqrt(3) * math.sqrt((1 - rho) / (1 + rho))
    assert d.std() == pytest.approx(expected, rel=0.05)


def test_random_loss_ratio_within_one_point() -> None:
    v = run(LinkConfig(loss=0.2))
    lost = sum(1 for x in v if not x.releases)
    assert abs(lost / N - 0.2) < 0.01
    assert all(x.causes == ('loss',) for x in v if not x.releases)


def loss_runs(verdicts: list) -> list[int]:
    runs, current = [], 0
    for v in verdicts:
        if not v.releases:
            current += 1
        elif current:
            runs.append(current)
            current = 0
    return runs


def test_correlated_loss_comes_in_longer_bursts() -> None:
    plain = loss_runs(run(LinkConfig(loss=0.3)))
    correlated = loss_runs(run(LinkConfig(loss=0.3, loss_correlation=0.8)))
    # netem's recurrence also pulls u towards 0.5, so bursts lengthen only moderately
    assert np.mean(correlated) > 1.2 * np.mean(plain)


def test_gilbert_elliott_bursts() -> None:
    p, r = 0.05, 0.25
    v = run(LinkConfig(loss_model='gemodel', ge_p=p, ge_r=r), n=50_000)
    runs = loss_runs(v)
    assert np.mean(runs) == pytest.approx(1 / r, rel=0.08)
    lost = sum(1 for x in v if not x.releases) / len(v)
    assert lost == pytest.approx(p / (p + r), abs=0.01)


def test_gilbert_elliott_state_loss_probabilities() -> None:
    p, r, bad_loss, good_loss = 0.1, 0.3, 0.5, 0.02
    v = run(LinkConfig(loss_model='gemodel', ge_p=p, ge_r=r, ge_1_h=bad_loss, ge_1_k=good_loss))
    expected = (r * good_loss + p * bad_loss) / (p + r)
    assert sum(1 for x in v if not x.releases) / N == pytest.approx(expected, abs=0.01)


def test_four_state_markov_stationary_loss() -> None:
    p13, p31, p32, p23, p14 = 0.05, 0.5, 0.2, 0.3, 0.02
    cfg = LinkConfig(loss_model='state', p13=p13, p31=p31, p32=p32, p23=p23, p14=p14)
    v = run(cfg, n=50_000)
    m = np.array([
        [1 - p13 - p14, 0, p13, p14],
        [0, 1 - p23, p23, 0],
        [p31, p32, 1 - p31 - p32, 0],
        [1, 0, 0, 0],
    ])
    w, vec = np.linalg.eig(m.T)
    pi = np.real(vec[:, np.argmin(abs(w - 1))])
    pi /= pi.sum()
    lost = sum(1 for x in v if not x.releases) / len(v)
    assert lost == pytest.approx(pi[2] + pi[3], abs=0.01)


def test_duplication_ratio_and_own_delays() -> None:
    v = run(LinkConfig(delay=0.3, jitter=0.05, duplicate=0.1))
    doubled = [x for x in v if len(x.releases) == 2]
    assert abs(len(doubled) / N - 0.1) < 0.01
    assert all(x.releases[0] != x.releases[1] for x in doubled)


def test_deadline_drops_exactly_the_late_ones() -> None:
    cfg = LinkConfig(delay=0.3, jitter=0.1, distribution='normal')
    free = run(cfg)
    bounded = run(LinkConfig(delay=0.3, jitter=0.1, distribution='normal', deadline=0.4))
    late = {i for i, v in enumerate(free) if v.releases[0] - i * PERIOD > 0.4}
    dropped = {i for i, v in enumerate(bounded) if not v.releases}
    assert late and dropped == late
    assert all(bounded[i].causes == ('deadline',) for i in dropped)
    kept = [i for i in range(N) if i not in late]
    assert all(bounded[i].releases == free[i].releases for i in kept)


def test_jitter_reorders_unless_order_is_preserved() -> None:
    cfg = dict(delay=0.3, jitter=0.1, distribution='normal')
    free = [v.releases[0] for v in run(LinkConfig(**cfg))]
    assert any(b < a for a, b in itertools.pairwise(free))
    kept = [v.releases[0] for v in run(LinkConfig(preserve_order=True, **cfg))]
    assert all(b >= a for a, b in itertools.pairwise(kept))
    assert min(r - i * PERIOD for i, r in enumerate(kept)) >= 0.3 - 0.4


def test_reorder_sends_a_fraction_at_once() -> None:
    v = run(LinkConfig(delay=0.3, reorder=0.25))
    immediate = sum(1 for i, x in enumerate(v) if x.releases[0] == i * PERIOD)
    assert abs(immediate / N - 0.25) < 0.01
    gap = run(LinkConfig(delay=0.3, reorder=1.0, reorder_gap=5), n=100)
    assert [i for i, x in enumerate(gap) if x.releases[0] == i * PERIOD] == list(range(4, 100, 5))


def test_same_seed_same_sequence() -> None:
    cfg = LinkConfig(delay=0.3, jitter=0.05, distribution='pareto', loss=0.1, duplicate=0.05)
    assert run(cfg, seed=3) == run(cfg, seed=3)
    assert run(cfg, seed=3) != run(cfg, seed=4)


def test_rate_serialisation_delay() -> None:
    link = Link(LinkConfig(delay=0.1, rate=30_000.0))
    first = link.send(0.0, 6000).releases[0]
    second = link.send(0.1, 6000).releases[0]  # arrives while the first is on the wire
    assert first == pytest.approx(0.1 + 0.2)
    assert second == pytest.approx(first + 0.2)
    later = link.send(10.0, 6000).releases[0]  # idle link: delay + serialisation only
    assert later == pytest.approx(10.0 + 0.1 + 0.2)


def test_rate_throughput_is_the_rate() -> None:
    v = run(LinkConfig(rate=50_000.0), n=1000, size=1000)  # offered 100 KB/s
    last = v[-1].releases[0]
    assert 1000 * 1000 / last == pytest.approx(50_000.0, rel=1e-6)


def test_queue_limit_tail_drops() -> None:
    v = run(LinkConfig(delay=1.0, queue_limit=10), n=300)
    accepted = [i for i, x in enumerate(v) if x.releases]
    # 10 in flight at most: the first 10, then one per release, each 1 s after
    assert accepted[:10] == list(range(10))
    assert accepted[10] == 100 and len(accepted) == 30
    assert all(v[i].causes == ('queue',) for i in range(10, 100))


def test_trace_replay_and_sample(tmp_path) -> None:
    path = tmp_path / 'owd.txt'
    path.write_text('# one-way delays [s]\n0.1\n0.25\n\n0.4  # spike\n')
    trace = load_trace(path)
    assert trace == (0.1, 0.25, 0.4)
    d = delays(run(LinkConfig(trace=trace), n=9))
    np.testing.assert_allclose(d, [0.1, 0.25, 0.4] * 3)
    s = delays(run(LinkConfig(trace=trace, trace_mode='sample')))
    assert set(np.round(s, 9)) == {0.1, 0.25, 0.4}
    assert s.mean() == pytest.approx(0.25, rel=0.02)


def test_bad_trace_names_the_field(tmp_path) -> None:
    path = tmp_path / 'bad.txt'
    path.write_text('0.1\nabc\n')
    with pytest.raises(LinkConfigError, match=r'trace_file.*line 2'):
        load_trace(path)
    with pytest.raises(LinkConfigError, match='trace_file'):
        load_trace(tmp_path / 'missing.txt')


@pytest.mark.parametrize(
    'field, value',
    [('delay', -0.1), ('jitter', math.nan), ('loss', 1.5), ('distribution', 'gauss'),
     ('loss_model', 'bursty'), ('reorder_gap', 0), ('queue_limit', -1), ('rate', math.inf)],
)
def test_config_validation_names_the_field(field: str, value: object) -> None:
    with pytest.raises(LinkConfigError) as err:
        LinkConfig(**{field: value})
    assert err.value.field == field and str(err.value).startswith(field)


def test_reconfigure_keeps_queue_state() -> None:
    link = Link(LinkConfig(delay=1.0, queue_limit=2))
    assert link.send(0.0, 1).releases and link.send(0.1, 1).releases
    link.reconfigure(LinkConfig(delay=0.1, queue_limit=2))
    assert link.send(0.2, 1).causes == ('queue',)  # the two earlier copies are still queued
    assert link.send(1.0, 1).releases == (1.1,)
