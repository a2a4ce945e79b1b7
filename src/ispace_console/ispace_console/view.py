"""The view the page shows, from one NC camera frame (no ROS imports).

One camera whose frames travel as JPEG: the bytes are sent untouched (the image is the
grid). Raw ``bgr8`` frames, or another compressed format, are JPEG-encoded. A camera array
(perception's ``calibration``): its tiled views are warped into one top-down picture on the
edge map's grid (``ispace_perception.mosaic.mosaic_image``), then encoded. The work is
returned as a conversion for :class:`~ispace_console.hub.Hub`, done only when a client
asks for the frame, off the loop's thread.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from ispace_common.image_codec import decode_bgr, encode_jpeg
from numpy.typing import NDArray

from ispace_console.goals import GridModel

JPEG_QUALITY = 80  # of the frames the console encodes itself


def fused_picture(bgr: NDArray[np.uint8], calibration: str,
                  model: GridModel) -> NDArray[np.uint8]:
    """A calibrated camera's or an array's frame as one top-down picture of ``model``'s grid."""
    from ispace_perception.top_down import top_down_picture  # the kernels on demand

    return top_down_picture(bgr, calibration, model.width * model.resolution,
                            model.height * model.resolution, model.resolution)


def frame_converter(raw: Any, to_bgr: Callable[[Any], NDArray[np.uint8]] | None,
                    calibration: str, model: GridModel | None
                    ) -> tuple[Any, Callable[[Any], bytes] | None] | None:
    """(raw, its conversion to JPEG bytes or None: sent as it is); None: nothing to show.

    :param raw: a frame's JPEG bytes (``to_bgr`` None), or what ``to_bgr`` decodes.
    :param calibration: perception's ``calibration`` ('' for one camera).
    :param model: the edge map's grid (a camera array's picture is drawn on it).
    """
    if calibration and model is None:
        return None  # the picture needs the grid
    if to_bgr is None and not calibration:
        return raw, None
    decode: Callable[[Any], NDArray[np.uint8]] = to_bgr if to_bgr is not None else decode_bgr

    def convert(r: Any) -> bytes:
        bgr = decode(r)
        if calibration and model is not None:
            bgr = fused_picture(bgr, calibration, model)
        return encode_jpeg(bgr, JPEG_QUALITY)
    return raw, convert
