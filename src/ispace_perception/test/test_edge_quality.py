"""Edge recall and false edges against known boundaries, and eq. (12)'s operation counts."""

from __future__ import annotations

import numpy as np
import pytest
from ispace_camera.render import boundary_pixels
from ispace_perception.edge_quality import (
    edge_detection_ops,
    edge_scores,
    template_matching_ops,
)


def _square() -> tuple[np.ndarray, np.ndarray]:
    mask = np.zeros((60, 80), bool)
    mask[20:40, 30:50] = True
    return mask, boundary_pixels(mask)


def test_recall_counts_found_boundary_within_the_tolerance():
    _, truth = _square()
    assert edge_scores(truth, truth).recall == 1.0
    shifted = np.roll(truth, 1, axis=1)  # one pixel off: still found
    s = edge_scores(shifted, truth)
    assert s.recall == 1.0 and s.false_pixels == 0
    far = np.roll(truth, 4, axis=1)  # the vertical sides four pixels off: lost
    assert 0.3 < edge_scores(far, truth).recall < 0.8
    half = truth.copy()
    half[:30] = False  # the top half lost
    assert edge_scores(half, truth).recall == pytest.approx(0.5, abs=0.1)
    assert edge_scores(np.zeros_like(truth), truth).recall == 0.0


def test_false_edges_are_far_from_every_boundary_and_ignore_masks_them():
    _, truth = _square()
    edges = truth.copy()
    edges[5, 5:15] = True  # ten false pixels far from the square
    s = edge_scores(edges, truth)
    assert s.false_pixels == 10 and s.edge_pixels == truth.sum() + 10
    assert s.false_share == pytest.approx(10 / s.edge_pixels)
    ignore = np.zeros_like(truth)
    ignore[:10, :20] = True
    assert edge_scores(edges, truth, ignore=ignore).false_pixels == 0
    other = np.zeros_like(truth)
    other[5, 4:16] = True  # a true edge that is not to be recalled
    scored = edge_scores(edges, truth, other_boundaries=other)
    assert scored.false_pixels == 0 and scored.recall == 1.0
    with pytest.raises(ValueError):
        edge_scores(edges[:10], truth)


def test_operation_counts_give_the_papers_eq_12():
    c_tm = template_matching_ops(320, 240)
    c_ed = edge_detection_ops(320, 240)
    assert (c_tm, c_ed) == (26_400_000, 3_573_521)  # the paper's C_TM and C_ED
    assert c_tm / c_ed == pytest.approx(7.39, abs=0.01)
    assert edge_detection_ops(320, 240, separable=True) == 313 * 233 * 14
    assert template_matching_ops(320, 240, channels=3, templates=2) == 6 * c_tm
