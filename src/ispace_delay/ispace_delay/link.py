"""A seeded, clock-free model of an impaired network link, with Linux netem's semantics.

``Link.send(t, size)`` says what the link does to one message sent at time ``t`` [s] with
``size`` [bytes]: the release time of every copy that gets through (none: dropped) and the
cause of every copy that does not. Time is whatever the caller's clock says (ROS time in the
relay), so the model is unit-testable without ROS. No ROS imports here.

What follows netem (tc-netem(8), net/sched/sch_netem.c) and where it differs:

- Jitter: ``delay + jitter * x`` where ``x`` is the distribution's value at a uniform
  ``u`` in [0, 1). The distributions are the closed forms of iproute2's table generators
  (``normal.c``, ``pareto.c``, ``paretonormal.c``), clipped like the tables at
  [-4, 4] (int16 / NETEM_DIST_SCALE): uniform ``2u - 1``; normal ``Phi^-1(u)``; pareto
  ``4/3 ((1 - u)^(-1/3) - 1.5)`` (Pareto a = 3 shifted to mean 0, range [-2/3, 4]);
  paretonormal ``(normal(u) + 3 pareto(u)) / 4`` (both at the same quantile, as in the
  table). A negative total delay is sent at once (0).
- Correlation: netem's ``get_crandom``: ``u_n = (1 - rho) v_n + rho u_(n-1)`` with ``v_n``
  fresh uniform. Like netem, this narrows the spread as ``rho`` grows (the lag-1
  autocorrelation of ``u`` is ``rho``; its std shrinks by ``sqrt((1 - rho) / (1 + rho))``)
  and, for random loss, changes the marginal loss ratio. Used for delay, random loss,
  duplication and reordering, each with its own state.
- Loss ``random``: lost when ``u < loss``. ``gemodel`` (Gilbert-Elliott, ``p r 1-h 1-k``):
  the message is lost with probability ``1-k`` in the good state and ``1-h`` in the bad
  state, the state it finds on arrival; then the state moves good->bad with ``p``,
  bad->good with ``r`` (mean bad sojourn 1/r messages). ``state`` (4-state Markov,
  ``p13 p31 p32 p23 p14``): states 1 (gap, received), 2 (burst, received), 3 (burst, lost),
  4 (isolated loss); each message moves the chain and is lost when it lands in 3 or 4
  (4 always returns to 1).
- Duplication: with probability ``duplicate`` a clone is made; as in netem, a loss of the
  original then only cancels the clone, and the clone faces the loss model once more. Every
  copy draws its own delay.
- Reordering: netem's ``reorder P gap G``: after ``G - 1`` normally delayed messages, the
  next is sent at once (no delay, no rate) with probability ``P``. Jitter also reorders,
  as with netem's tfifo, unless ``preserve_order`` is set: then a copy is never released
  before the one sent before it (netem with a pfifo child).
- Rate [bytes/s]: netem's serialisation: release = ``max(previous release, t + delay) +
  size / rate``, i.e. a 6 KB frame at 30 KB/s takes 0.2 s and queues behind earlier ones.
- Queue limit: copies in flight (sent, not yet released) are at most ``queue_limit``; the
  next is tail-dropped (netem ``limit``, counted after loss as in netem).
- Deadline (not in netem; the paper's packet deadline): a copy whose delay
  (release - send) would exceed ``deadline`` is dropped instead of queued, so it uses
  neither the rate nor the queue.
- Trace: measured one-way delays [s] replace ``delay`` and jitter (``replay``: in order,
  cycling; ``sample``: drawn uniformly with replacement).

Probabilities are fractions in [0, 1] (netem takes percent).
"""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist
from typing import NamedTuple

DISTRIBUTIONS = ('uniform', 'normal', 'pareto', 'paretonormal')
LOSS_MODELS = ('random', 'gemodel', 'state')
TRACE_MODES = ('replay', 'sample')
DROP_CAUSES = ('loss', 'queue', 'deadline')

_TABLE_LIMIT = 32767 / 8192  # netem's tables are int16 scaled by NETEM_DIST_SCALE = 8192
_U_EPS = 1e-12
_inv_cdf = NormalDist().inv_cdf


class LinkConfigError(ValueError):
    """A bad LinkConfig value; ``field`` names it and the message starts with it."""

    def __init__(self, field: str, text: str) -> None:
        super().__init__(f'{field}: {text}')
        self.field = field
        self.text = text


def _pareto(u: float) -> float:
    root: float = (1.0 - u) ** (-1.0 / 3.0)  # a float for u < 1 (typeshed says Any)
    return min(4.0 / 3.0 * (root - 1.5), _TABLE_LIMIT)


def _normal(u: float) -> float:
    return max(-_TABLE_LIMIT, min(_inv_cdf(min(max(u, _U_EPS), 1.0 - _U_EPS)), _TABLE_LIMIT))


def distribution_value(name: str, u: float) -> float:
    """The unit jitter of distribution ``name`` at quantile ``u`` in [0, 1) (see module doc)."""
    if name == 'uniform':
        return 2.0 * u - 1.0
    if name == 'normal':
        return _normal(u)
    if name == 'pareto':
        return _pareto(u)
    if name == 'paretonormal':
        return (_normal(u) + 3.0 * _pareto(u)) / 4.0
    raise ValueError(f'unknown distribution {name!r}')


@dataclass(frozen=True)
class LinkConfig:
    """The link's impairments. Times in seconds, sizes in bytes, probabilities in [0, 1].

    Zero disables ``rate``, ``queue_limit`` and ``deadline``.
    """

    delay: float = 0.0  # [s] fixed one-way delay
    jitter: float = 0.0  # [s] scale of the delay distribution
    distribution: str = 'uniform'
    correlation: float = 0.0  # delay correlation (netem's rho)
    loss_model: str = 'random'
    loss: float = 0.0  # random model: loss probability
    loss_correlation: float = 0.0
    ge_p: float = 0.0  # gemodel: good -> bad
    ge_r: float = 1.0  # gemodel: bad -> good
    ge_1_h: float = 1.0  # gemodel: loss probability in the bad state
    ge_1_k: float = 0.0  # gemodel: loss probability in the good state
    p13: float = 0.0  # state model transition probabilities (tc's defaults)
    p31: float = 1.0
    p32: float = 0.0
    p23: float = 1.0
    p14: float = 0.0
    duplicate: float = 0.0
    duplicate_correlation: float = 0.0
    reorder: float = 0.0  # probability that a message skips the delay
    reorder_correlation: float = 0.0
    reorder_gap: int = 1
    preserve_order: bool = False
    rate: float = 0.0  # [bytes/s]
    queue_limit: int = 0  # [messages in flight]
    deadline: float = 0.0  # [s]
    trace: tuple[float, ...] = ()  # [s] measured one-way delays
    trace_mode: str = 'replay'

    def __post_init__(self) -> None:
        for name in ('delay', 'jitter', 'rate', 'deadline'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise LinkConfigError(name, f'{value!r} must be a finite number >= 0')
        for name in (
            'correlation', 'loss', 'loss_correlation', 'ge_p', 'ge_r', 'ge_1_h', 'ge_1_k',
            'p13', 'p31', 'p32', 'p23', 'p14', 'duplicate', 'duplicate_correlation',
            'reorder', 'reorder_correlation',
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
                raise LinkConfigError(name, f'{value!r} must be a probability in [0, 1]')
        for name, choices in (
            ('distribution', DISTRIBUTIONS),
            ('loss_model', LOSS_MODELS),
            ('trace_mode', TRACE_MODES),
        ):
            if getattr(self, name) not in choices:
                raise LinkConfigError(
                    name, f'{getattr(self, name)!r} is not one of {", ".join(choices)}'
                )
        if self.p13 + self.p14 > 1.0 + 1e-12:
            raise LinkConfigError('p14', 'p13 + p14 must be at most 1')
        if self.p31 + self.p32 > 1.0 + 1e-12:
            raise LinkConfigError('p32', 'p31 + p32 must be at most 1')
        if not (isinstance(self.reorder_gap, int) and self.reorder_gap >= 1):
            raise LinkConfigError('reorder_gap', f'{self.reorder_gap!r} must be an int >= 1')
        if not (isinstance(self.queue_limit, int) and self.queue_limit >= 0):
            raise LinkConfigError('queue_limit', f'{self.queue_limit!r} must be an int >= 0')
        if self.reorder > 0 and self.preserve_order:
            raise LinkConfigError('reorder', 'reorder > 0 contradicts preserve_order')
        if any(not (math.isfinite(d) and d >= 0) for d in self.trace):
            raise LinkConfigError('trace', 'every delay must be a finite number >= 0')


def load_trace(path: str | Path) -> tuple[float, ...]:
    """Read one-way delays [s], one per line; blank lines and ``#`` comments are skipped.

    :raises LinkConfigError: (field ``trace_file``) unreadable, not a number, negative, empty.
    """
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as exc:
        raise LinkConfigError('trace_file', f'cannot read {str(path)!r}: {exc}') from exc
    delays = []
    for number, line in enumerate(lines, 1):
        text = line.split('#', 1)[0].strip()
        if not text:
            continue
        try:
            value = float(text)
        except ValueError:
            raise LinkConfigError(
                'trace_file', f'{str(path)!r} line {number}: {text!r} is not a number'
            ) from None
        if not (math.isfinite(value) and value >= 0):
            raise LinkConfigError(
                'trace_file', f'{str(path)!r} line {number}: {value} is not a delay >= 0'
            )
        delays.append(value)
    if not delays:
        raise LinkConfigError('trace_file', f'{str(path)!r} holds no delay')
    return tuple(delays)


class Verdict(NamedTuple):
    """What the link did to one message."""

    releases: tuple[float, ...]  # [s] release time of every delivered copy (empty: dropped)
    causes: tuple[str, ...]  # the cause (see DROP_CAUSES) of every copy not delivered


class _Correlated:
    """netem's correlated uniform generator (get_crandom)."""

    __slots__ = ('last',)

    def __init__(self, rng: random.Random) -> None:
        self.last = rng.random()

    def draw(self, rng: random.Random, rho: float) -> float:
        if rho == 0.0:
            return rng.random()
        self.last = (1.0 - rho) * rng.random() + rho * self.last
        return self.last


class Link:
    """The impairment model; ``send`` is called in order of non-decreasing send time."""

    def __init__(self, config: LinkConfig, seed: int | None = 0) -> None:
        """:param seed: ``None`` seeds from the OS (not reproducible)."""
        self.config = config
        self._rng = random.Random(seed)
        self._delay_u = _Correlated(self._rng)
        self._loss_u = _Correlated(self._rng)
        self._dup_u = _Correlated(self._rng)
        self._reorder_u = _Correlated(self._rng)
        self._ge_bad = False
        self._state = 1  # 4-state chain
        self._trace_index = 0
        self._reorder_counter = 0
        self._last_release = -math.inf  # [s] latest release of a normally delayed copy
        self._in_flight: list[float] = []  # heap of release times [s]

    def reconfigure(self, config: LinkConfig) -> None:
        """Apply a new config, keeping the random state, the queue and the chain states."""
        if config.loss_model != self.config.loss_model:
            self._ge_bad = False
            self._state = 1
        if config.trace != self.config.trace:
            self._trace_index = 0
        self.config = config

    def reseed(self, seed: int | None) -> None:
        """Restart the random sequence from ``seed`` (``None``: from the OS)."""
        self._rng.seed(seed)

    def forget(self) -> None:
        """Forget the copies in flight (after the caller's clock jumped backwards)."""
        self._in_flight.clear()
        self._last_release = -math.inf

    @property
    def in_flight(self) -> int:
        """Copies sent and not yet released, as of the last ``send``."""
        return len(self._in_flight)

    def send(self, t: float, size: int) -> Verdict:
        """Send one message of ``size`` [bytes] at ``t`` [s]."""
        c = self.config
        rng = self._rng
        in_flight = self._in_flight
        while in_flight and in_flight[0] <= t:
            heapq.heappop(in_flight)
        duplicated = c.duplicate > 0.0 and (
            self._dup_u.draw(rng, c.duplicate_correlation) < c.duplicate
        )
        if self._lost():
            if not duplicated:
                return Verdict((), ('loss',))
            duplicated = False  # the loss took the clone's place
        releases: list[float] = []
        causes: list[str] = []
        self._enqueue(t, size, releases, causes)
        if duplicated:
            if self._lost():
                causes.append('loss')
            else:
                self._enqueue(t, size, releases, causes)
        return Verdict(tuple(releases), tuple(causes))

    def _enqueue(self, t: float, size: int, releases: list[float], causes: list[str]) -> None:
        c = self.config
        if c.queue_limit and len(self._in_flight) >= c.queue_limit:
            causes.append('queue')
            return
        delay = self._draw_delay()  # drawn for every queued copy, so seeds replay exactly
        if c.reorder > 0.0:
            if self._reorder_counter >= c.reorder_gap - 1 and (
                self._reorder_u.draw(self._rng, c.reorder_correlation) < c.reorder
            ):
                self._reorder_counter = 0
                releases.append(t)  # sent at once: overtakes the delayed ones
                return
            self._reorder_counter += 1
        release = t + delay
        if c.rate > 0.0:
            release = max(release, self._last_release) + size / c.rate
        elif c.preserve_order:
            release = max(release, self._last_release)
        if c.deadline > 0.0 and release - t > c.deadline:
            causes.append('deadline')
            return
        self._last_release = max(self._last_release, release)
        heapq.heappush(self._in_flight, release)
        releases.append(release)

    def _draw_delay(self) -> float:
        c = self.config
        if c.trace:
            if c.trace_mode == 'sample':
                return c.trace[self._rng.randrange(len(c.trace))]
            value = c.trace[self._trace_index % len(c.trace)]
            self._trace_index += 1
            return value
        if c.jitter == 0.0:
            return c.delay
        u = self._delay_u.draw(self._rng, c.correlation)
        return max(0.0, c.delay + c.jitter * distribution_value(c.distribution, u))

    def _lost(self) -> bool:
        c = self.config
        rng = self._rng
        if c.loss_model == 'random':
            return c.loss > 0.0 and self._loss_u.draw(rng, c.loss_correlation) < c.loss
        if c.loss_model == 'gemodel':
            bad = self._ge_bad
            if rng.random() < (c.ge_r if bad else c.ge_p):
                self._ge_bad = not bad
            return rng.random() < (c.ge_1_h if bad else c.ge_1_k)
        # 4-state Markov chain, as netem's loss_4state
        u = rng.random()
        s = self._state
        if s == 1:
            if u < c.p14:
                self._state = 4
            elif u < c.p14 + c.p13:
                self._state = 3
        elif s == 2:
            if u < c.p23:
                self._state = 3
        elif s == 3:
            if u < c.p32:
                self._state = 2
            elif u < c.p32 + c.p31:
                self._state = 1
        else:
            self._state = 1
        return self._state >= 3
