"""The GSM table: bilinear, clamped, in (0, 1]; the packaged table loads."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ispace_control.gsm import GainTable, load_gain_table


def test_interpolation_and_clamping() -> None:
    t = GainTable(delays=np.array([0.0, 1.0]), abs_a=np.array([0.0, 10.0]),
                  gain=np.array([[1.0, 0.8], [0.6, 0.2]]))
    assert t(0.0, 0.0) == pytest.approx(1.0)
    assert t(0.5, 5.0) == pytest.approx((1.0 + 0.8 + 0.6 + 0.2) / 4)
    assert t(5.0, 100.0) == pytest.approx(0.2)
    assert t(-1.0, -1.0) == pytest.approx(1.0)
    assert t(1.0, math.inf) == pytest.approx(0.2)


def test_bad_table_is_refused() -> None:
    with pytest.raises(ValueError):
        GainTable(delays=np.array([0.0, 1.0]), abs_a=np.array([0.0]),
                  gain=np.array([[1.5], [0.5]]))
    with pytest.raises(ValueError):
        GainTable(delays=np.array([1.0, 0.0]), abs_a=np.array([0.0]),
                  gain=np.array([[1.0], [0.5]]))


def test_packaged_table_loads() -> None:
    t = load_gain_table(None, 'gsm')
    assert np.all((t.gain > 0.0) & (t.gain <= 1.0))
    assert t.delays[0] == 0.0 and t.delays[-1] >= 1.2
    # tuned on the paper NC's loop (ispace gsm-tune): no slow-down without delay, a gain
    # that falls with the delay, and a row that falls with |A|
    assert t(0.0, 0.0) == 1.0 and t(1.2, 0.0) < t(0.3, 0.0) < 1.0
    assert any(row[-1] < row[0] for row in t.gain)


def test_missing_mode_is_an_error(tmp_path) -> None:
    p = tmp_path / 't.yaml'
    p.write_text('delays: [0, 1]\nabs_a: [0]\nmodes: {}\n')
    with pytest.raises(ValueError, match='no gain table'):
        load_gain_table(p, 'gsm')
