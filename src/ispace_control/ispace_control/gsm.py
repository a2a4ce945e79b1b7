"""The gain-scheduling table beta(delay, |A|) of the GSM mode (no ROS).

The table is a YAML file: ``delays`` [s] (total loop delay: pose age + expected downlink),
``abs_a`` [1/m], and under ``modes: gsm:`` a ``gain`` matrix with one row per delay and one
column per |A|. ``ispace gsm-tune`` (``ispace_experiments.gsm_tune``) computes it on the whole
loop of the paper's NC; the packaged default is ``ispace_control/data/gsm_table.yaml``.
Reads are bilinear in (delay, |A|) and clamped to the table's edges, so the gain is always
within the table's values, in (0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

DEFAULT_TABLE = Path(__file__).resolve().parent / 'data' / 'gsm_table.yaml'


@dataclass(frozen=True, kw_only=True)
class GainTable:
    """beta on a rectilinear (delay [s], |A| [1/m]) grid."""

    delays: NDArray[np.float64]
    abs_a: NDArray[np.float64]
    gain: NDArray[np.float64]  # (len(delays), len(abs_a)), in (0, 1]

    def __post_init__(self) -> None:
        if self.gain.shape != (len(self.delays), len(self.abs_a)):
            raise ValueError(
                f'gain table is {self.gain.shape}, expected '
                f'({len(self.delays)}, {len(self.abs_a)})'
            )
        if np.any(np.diff(self.delays) <= 0) or np.any(np.diff(self.abs_a) <= 0):
            raise ValueError('gain table axes must be strictly increasing')
        if not np.all((self.gain > 0.0) & (self.gain <= 1.0)):
            raise ValueError('gain table values must be in (0, 1]')

    def __call__(self, delay: float, abs_a: float) -> float:
        """beta(delay [s], |A| [1/m]), bilinear, clamped to the table's range."""
        d = float(np.clip(delay, self.delays[0], self.delays[-1]))
        a = self.abs_a[-1] if not math.isfinite(abs_a) else abs_a
        a = float(np.clip(a, self.abs_a[0], self.abs_a[-1]))
        per_delay = np.array([np.interp(a, self.abs_a, row) for row in self.gain])
        return float(np.interp(d, self.delays, per_delay))


def load_gain_table(path: str | Path | None, mode: str) -> GainTable:
    """The ``mode`` table (``'gsm'``) of a YAML file.

    :param path: the file; None or '' reads the packaged default.
    :raises ValueError: a missing mode or a malformed table.
    """
    p = Path(path) if path else DEFAULT_TABLE
    with p.open() as f:
        doc = yaml.safe_load(f)
    try:
        gain = doc['modes'][mode]['gain']
    except (KeyError, TypeError) as exc:
        raise ValueError(f'{p}: no gain table for mode {mode!r}') from exc
    return GainTable(
        delays=np.asarray(doc['delays'], dtype=float),
        abs_a=np.asarray(doc['abs_a'], dtype=float),
        gain=np.asarray(gain, dtype=float),
    )
