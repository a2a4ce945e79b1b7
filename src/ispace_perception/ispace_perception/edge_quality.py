"""How good an edge map is against the true boundaries, and what each detector costs (no ROS).

- :func:`edge_scores`: the recall of the true boundary pixels (a true pixel counts as found
  when an edge lies within ``tolerance_px`` of it) and the false edges (edge pixels farther
  than ``false_px`` from every true boundary), as the paper's Fig. 26 shows lost and extra
  edges under changed lighting.
- :func:`template_matching_ops`, :func:`edge_detection_ops`: multiply-adds of a sliding
  window over a frame, the paper's eq. (12) count, for the paper's kernels and for ours.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class EdgeScores:
    """An edge map scored against the true boundaries.

    :param recall: share of the true boundary pixels with an edge within the tolerance.
    :param false_share: share of the edge pixels (outside ``ignore``) that are false.
    :param false_pixels: edge pixels farther than ``false_px`` from every true boundary.
    :param edge_pixels: edge pixels outside ``ignore``.
    :param boundary_pixels: true boundary pixels scored for recall.
    """

    recall: float
    false_share: float
    false_pixels: int
    edge_pixels: int
    boundary_pixels: int


def _distance_to(mask: NDArray[np.bool_]) -> NDArray[np.float32]:
    """Euclidean distance [px] of every pixel to the nearest True pixel of ``mask``."""
    if not mask.any():
        return np.full(mask.shape, np.inf, np.float32)
    dist = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.asarray(dist, dtype=np.float32)


def edge_scores(edges: NDArray[np.bool_], boundary: NDArray[np.bool_], *,
                tolerance_px: float = 1.5, false_px: float = 2.0,
                ignore: NDArray[np.bool_] | None = None,
                other_boundaries: NDArray[np.bool_] | None = None) -> EdgeScores:
    """Recall of ``boundary`` by ``edges`` and the false edges, both images (H, W) bool.

    :param tolerance_px: a boundary pixel is found with an edge pixel this close [px]
        (1.5: an 8-neighbour).
    :param false_px: an edge pixel farther than this from every boundary is false [px].
    :param ignore: pixels whose edges are neither scored nor false (the robots).
    :param other_boundaries: true edges that are not to be recalled but are not false
        either (a robot's rim and marker).
    :raises ValueError: images of different shapes.
    """
    edges = np.asarray(edges, dtype=bool)
    boundary = np.asarray(boundary, dtype=bool)
    if edges.shape != boundary.shape:
        raise ValueError(f'edges {edges.shape} and boundary {boundary.shape} differ in shape')
    keep = np.ones_like(edges) if ignore is None else ~np.asarray(ignore, dtype=bool)
    scored = edges & keep
    to_edge = _distance_to(scored)
    truth = boundary & keep
    found = int((truth & (to_edge <= tolerance_px)).sum())
    total = int(truth.sum())
    true_any = boundary if other_boundaries is None else boundary | other_boundaries
    false = int((scored & (_distance_to(true_any) > false_px)).sum())
    n_edges = int(scored.sum())
    return EdgeScores(recall=found / total if total else 1.0,
                      false_share=false / n_edges if n_edges else 0.0,
                      false_pixels=false, edge_pixels=n_edges, boundary_pixels=total)


def window_ops(width: int, height: int, kernel: int) -> int:
    """Multiply-adds of one ``kernel`` x ``kernel`` window slid over a frame, valid part.

    The paper's count: (W - k) (H - k) positions of k^2 products each.
    """
    return max(0, width - kernel) * max(0, height - kernel) * kernel * kernel


def template_matching_ops(width: int, height: int, *, size_px: int = 20, channels: int = 1,
                          templates: int = 1) -> int:
    """Eq. (12)'s C_TM: ``templates`` ``size_px`` square templates matched on every channel."""
    return templates * channels * window_ops(width, height, size_px)


def edge_detection_ops(width: int, height: int, *, ksize: int = 7, channels: int = 1,
                       kernels: int = 1, separable: bool = False) -> int:
    """Eq. (12)'s C_ED: ``kernels`` ``ksize`` square kernels on every channel.

    :param separable: count each kernel as a row and a column pass (2 k products a pixel),
        as a separable filter runs, instead of k^2.
    """
    if not separable:
        return kernels * channels * window_ops(width, height, ksize)
    return kernels * channels * 2 * ksize * max(0, width - ksize) * max(0, height - ksize)
