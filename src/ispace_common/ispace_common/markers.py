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
"""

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
MAX_ROBOTS = len(MARKER_PALETTE_BGR)

ID_OFFSET = -0.45  # [R]
ID_RADIUS = 0.38  # [R]
HEADING_OFFSET = 0.5  # [R]
HEADING_RADIUS = 0.3  # [R]
CENTRE_FRACTION = -ID_OFFSET / (HEADING_OFFSET - ID_OFFSET)
