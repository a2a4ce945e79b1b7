"""Byte-level fuzz cases of a serialized message, and the figures a fuzz run checks (no ROS).

:func:`byte_cases` turns one valid CDR message into seeded, deterministic variants: 1 to 4
bit flips (most cases, so that most still deserialise and reach the callback), a 4-byte
word that may be a length prefix set to a huge value, truncations, extensions with random
bytes, and random bytes of random length. :class:`FuzzStats` collects the time of each
callback and the process's resident memory.
"""

from __future__ import annotations

import math
import os
import struct
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

# (kind, weight): bit flips dominate so that most cases deserialise.
CASE_KINDS = (('flip', 0.6), ('length', 0.12), ('extend', 0.1), ('truncate', 0.1),
              ('random', 0.08))
_HUGE = (0xFFFFFFFF, 0x7FFFFFFF, 0x80000000, 0x10000000, 0x00FFFFFF)
_HEADER = 4  # the CDR encapsulation header, flipped too but rarely
MAX_CALLBACK = 0.05  # [s] the bound on one callback of a fuzzed node
MAX_RSS_GROWTH = 50_000_000  # [bytes] the bound on a fuzz run's memory growth
RETRIES = 3  # re-runs of a call over MAX_CALLBACK before it counts as slow


def _flip(rng: np.random.Generator, base: bytes) -> bytes:
    out = bytearray(base)
    for _ in range(int(rng.integers(1, 5))):
        bit = int(rng.integers(0, len(out) * 8))
        out[bit // 8] ^= 1 << (bit % 8)
    return bytes(out)


def _length(rng: np.random.Generator, base: bytes) -> bytes:
    """A 4-aligned word that looks like a sequence or string length, set to a huge value."""
    words = [i for i in range(_HEADER, len(base) - 3, 4)
             if 0 < struct.unpack_from('<I', base, i)[0] <= len(base)]
    if not words:
        words = list(range(_HEADER, max(_HEADER + 1, len(base) - 3), 4))
    out = bytearray(base)
    at = words[int(rng.integers(0, len(words)))]
    if at + 4 <= len(out):
        struct.pack_into('<I', out, at, _HUGE[int(rng.integers(0, len(_HUGE)))])
    return bytes(out)


def _truncate(rng: np.random.Generator, base: bytes) -> bytes:
    return base[:int(rng.integers(0, len(base)))]


def _extend(rng: np.random.Generator, base: bytes) -> bytes:
    return base + rng.bytes(int(rng.integers(1, 64)))


def _random(rng: np.random.Generator, base: bytes) -> bytes:
    return rng.bytes(int(rng.integers(0, 2 * len(base) + 8)))


_MAKERS = {'flip': _flip, 'length': _length, 'truncate': _truncate, 'extend': _extend,
           'random': _random}


def byte_cases(base: bytes, n: int, *, seed: int) -> Iterator[tuple[str, bytes]]:
    """``n`` (kind, bytes) variants of the serialized message ``base``, the same for a seed."""
    rng = np.random.default_rng(seed)
    kinds = [k for k, _ in CASE_KINDS]
    weights = np.array([w for _, w in CASE_KINDS])
    picks = rng.choice(len(kinds), size=n, p=weights / weights.sum())
    for pick in picks:
        kind = kinds[int(pick)]
        yield kind, _MAKERS[kind](rng, base)


def rss_bytes() -> int:
    """The resident set size of this process [bytes] (Linux ``/proc/self/statm``)."""
    with open('/proc/self/statm') as fh:
        pages = int(fh.read().split()[1])
    return pages * os.sysconf('SC_PAGE_SIZE')


@dataclass
class FuzzStats:
    """What a fuzz run saw: cases per outcome, the slowest callback, the memory growth."""

    cases: Counter[str] = field(default_factory=Counter)  # 'called', 'undeserialisable', kinds
    slowest: float = 0.0  # [s] of one callback
    rss_start: int = field(default_factory=rss_bytes)  # [bytes]
    rss_peak: int = 0  # [bytes]

    def timed(self, call: Callable[..., object], *args: object) -> None:
        """Run ``call(*args)``, keeping the slowest duration.

        A call over :data:`MAX_CALLBACK` is run again (as a duplicate message would be), up
        to :data:`RETRIES` times, and its fastest run counts: a stall of the whole process
        on a loaded machine does not repeat, a slow path does.
        """
        took = math.inf
        for _ in range(1 + RETRIES):
            start = time.perf_counter()
            call(*args)
            took = min(took, time.perf_counter() - start)
            if took < MAX_CALLBACK:
                break
            self.cases['retimed'] += 1
        if took > self.slowest:
            self.slowest = took

    def sample_rss(self) -> None:
        """Note the resident set size now."""
        self.rss_peak = max(self.rss_peak, rss_bytes())

    @property
    def rss_growth(self) -> int:
        """Peak resident set size above the start [bytes]."""
        return max(0, self.rss_peak - self.rss_start)

    def problems(self, *, min_called: int = 0, max_call: float = MAX_CALLBACK,
                 max_rss_growth: int = MAX_RSS_GROWTH) -> list[str]:
        """What broke the fuzz run's bounds (empty when none did)."""
        out = []
        if self.cases['called'] < min_called:
            out.append(f'only {self.cases["called"]} cases reached the callback '
                       f'(< {min_called}): {dict(self.cases)}')
        if self.slowest >= max_call:
            out.append(f'slowest callback {self.slowest * 1e3:.1f} ms (>= {max_call * 1e3} ms)')
        if self.rss_growth >= max_rss_growth:
            out.append(f'RSS grew {self.rss_growth / 1e6:.1f} MB (>= {max_rss_growth / 1e6} MB)')
        return out
