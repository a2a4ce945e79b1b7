"""The Sec. VII figures of one world's frame: edge share, memory and uplink bytes."""

from __future__ import annotations

import pytest
from ispace_experiments.sec7 import world_figures


def test_a_world_s_frame_figures_are_consistent():
    f = world_figures('default', seed=0)
    n = f['pixels']
    assert n == 320 * 240
    assert 0.1 < f['edge_share_pct'] < 20.0  # some edges, most of the floor free
    assert f['edge_map_kb'] == pytest.approx(n / 1000, abs=0.1)
    assert f['edge_map_1bit_kb'] == pytest.approx(n / 8000, abs=0.1)
    assert f['field_sent_kb'] == pytest.approx(8 * n / 1000, abs=0.1)
    assert f['raw_frame_kb'] == pytest.approx(3 * n / 1000, abs=0.1)
    # the lossless edge map is smaller than the JPEG frame, which is smaller than raw
    assert 0 < f['edge_png_kb'] < f['jpeg_kb'] < f['raw_frame_kb']
    assert f['solver_arrays_kb'] > f['edge_map_kb']


def test_more_obstacles_give_more_edge_pixels():
    assert world_figures('cluttered', 0)['edge_share_pct'] > world_figures(
        'empty', 0)['edge_share_pct']
