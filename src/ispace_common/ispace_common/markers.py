"""Geometry and colours of the UGV top marker, shared by the camera and perception.

Seen from above, a UGV of body radius ``R`` is drawn as a filled disc of ``BODY_BGR`` and
radius ``R``, with two marker discs on its heading axis (offsets along the heading, in
units of ``R``):

- the id disc, colour ``MARKER_PALETTE_BGR[marker_id]``, centre at ``ID_OFFSET * R``,
  radius ``ID_RADIUS * R`` (behind the centre);
- the heading disc, colour ``HEADING_BGR``, centre at ``HEADING_OFFSET * R``, radius
  ``HEADING_RADIUS * R`` (ahead of the centre).

The robot centre is on the segment from the id disc to the heading disc, at the fraction
``CENTRE_FRACTION`` of its length from the id disc; the heading is the segment's direction.

A world may instead give every robot a fiducial tag (``MARKER_KINDS``: OpenCV's ArUco 4x4
and AprilTag 36h11 dictionaries): a white square plate of side ``TAG_SIDE * 2 R`` centred on
the top (its corners reach past the body disc), carrying the tag of ``marker_id`` inset by
one module of white (the quiet zone a detector needs), the tag's top edge toward the
heading.
"""

import cv2
import numpy as np
from numpy.typing import NDArray

BODY_BGR: tuple[int, int, int] = (40, 40, 40)
HEADING_BGR: tuple[int, int, int] = (255, 255, 255)

# Five well separated hues (BGR): red, green, blue, yellow, magenta; index = marker id.
MARKER_PALETTE_BGR: tuple[tuple[int, int, int], ...] = (
    (30, 30, 230),
    (40, 200, 40),
    (230, 90, 20),
    (20, 220, 230),
    (210, 40, 210),
)
MAX_ROBOTS = len(MARKER_PALETTE_BGR)  # robots told apart by the discs

# The marker families of a world's ``markers`` key: OpenCV's dictionary, its data bits a side.
TAG_FAMILIES: dict[str, tuple[int, int]] = {
    'aruco_4x4_50': (cv2.aruco.DICT_4X4_50, 4),
    'apriltag_36h11': (cv2.aruco.DICT_APRILTAG_36h11, 6),
}
MARKER_KINDS = ('discs', *TAG_FAMILIES)
TAG_SIDE = 0.8  # [2 R]: the tag's side on a robot's top
MIN_PX_PER_MODULE = 3.0  # [px] a tag's module needs to be found reliably


def marker_ids(kind: str) -> int:
    """How many robots a marker family tells apart."""
    if kind == 'discs':
        return MAX_ROBOTS
    dictionary = cv2.aruco.getPredefinedDictionary(TAG_FAMILIES[kind][0])
    return int(dictionary.bytesList.shape[0])


# The largest marker id of any family: the range of a node's ``marker_id``.
MAX_MARKER_ID = max(marker_ids(kind) for kind in MARKER_KINDS) - 1


def tag_modules(kind: str) -> int:
    """Modules across a tag of the family: its data bits and a one-module black border."""
    return TAG_FAMILIES[kind][1] + 2


def tag_image(kind: str, marker_id: int, side_px: int) -> NDArray[np.uint8]:
    """The tag of ``marker_id``, ``side_px`` square, black on white, its top row first."""
    dictionary = cv2.aruco.getPredefinedDictionary(TAG_FAMILIES[kind][0])
    image: NDArray[np.uint8] = np.asarray(
        cv2.aruco.generateImageMarker(dictionary, marker_id, side_px), np.uint8)
    return image

ID_OFFSET = -0.45  # [R]
ID_RADIUS = 0.38  # [R]
HEADING_OFFSET = 0.5  # [R]
HEADING_RADIUS = 0.3  # [R]
CENTRE_FRACTION = -ID_OFFSET / (HEADING_OFFSET - ID_OFFSET)


def tag_plate(kind: str, marker_id: int, side_px: int) -> NDArray[np.uint8]:
    """The robot's plate, ``side_px`` square (grey): white, the tag inset by one module."""
    modules = tag_modules(kind) + 2
    module_px = side_px / modules
    inner = max(tag_modules(kind), round(side_px - 2 * module_px))
    plate = np.full((side_px, side_px), 255, np.uint8)
    start = (side_px - inner) // 2
    plate[start:start + inner, start:start + inner] = tag_image(kind, marker_id, inner)
    return plate
