"""A run's camera array: ``--cameras KxL`` or the world's ``cameras``, as node parameters.

The array's calibration is written to the run's folder (``cameras.yaml``) and given to the
camera (which renders and tiles the views) and to every perception (which fuses them into
one workspace grid of ``grid_resolution`` metres: one cell per view pixel of the coarsest
view).
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from ispace_common.camera_array import (
    DEFAULT_OVERLAP,
    CalibrationError,
    CameraArray,
    grid_views,
    load_calibration,
    write_calibration,
)
from ispace_sim.world import World
from numpy.typing import NDArray

CALIBRATION_FILE = 'cameras.yaml'
VIEW_SIZE_PX = (320, 240)  # each view of a --cameras array (the paper's camera)
# The overlap band of a --cameras array: 4 body radii + 2 cm (ispace_common.camera_array),
# at least DEFAULT_OVERLAP.
OVERLAP_PER_RADIUS, OVERLAP_EXTRA = 4.0, 0.02  # [1], [m]


class CameraSpecError(ValueError):
    """A ``--cameras`` value or a world's camera array that cannot be used."""


def parse_spec(spec: str) -> tuple[int, int]:
    """(columns, rows) of a ``KxL`` spec such as ``2x2``.

    :raises CameraSpecError: naming the flag.
    """
    m = re.fullmatch(r'\s*([1-8])\s*[xX]\s*([1-8])\s*', spec)
    if m is None:
        raise CameraSpecError(f'--cameras: expected COLUMNSxROWS, each 1 to 8 (such as 2x2), '
                              f'got {spec!r}')
    return int(m.group(1)), int(m.group(2))


def run_array(spec: str | None, world: World) -> CameraArray | None:
    """The run's camera array: ``spec`` (``KxL``), else the world's, else None (one camera)."""
    if spec is None:
        return world.cameras
    cols, rows = parse_spec(spec)
    radius = max((r.body_radius for r in world.robots), default=0.12)
    overlap = max(DEFAULT_OVERLAP, OVERLAP_PER_RADIUS * radius + OVERLAP_EXTRA)
    try:
        return grid_views(world.width, world.height, cols, rows, width_px=VIEW_SIZE_PX[0],
                          height_px=VIEW_SIZE_PX[1], overlap=overlap)
    except CalibrationError as exc:
        raise CameraSpecError(f'--cameras {spec}: {exc}') from None


def array_parameters(spec: str | None, world: World,
                     out: Path) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """(camera, perception) parameters of the run's camera array; None: one camera.

    Writes ``out/cameras.yaml``. The perception parameters are the same for every robot;
    ``grid_resolution`` [m] is the cell of the edge map (and of the run's overlay).
    """
    array = run_array(spec, world)
    if array is None:
        return None
    out.mkdir(parents=True, exist_ok=True)
    path = (out / CALIBRATION_FILE).resolve()
    write_calibration(path, array)
    resolution = round(max(v.resolution() for v in array.views), 9)  # [m]
    return ({'calibration': str(path)},
            {'calibration': str(path), 'grid_resolution': resolution})


def workspace_picture(frame: NDArray[np.uint8], calibration: str | Path, world: World,
                      resolution: float) -> NDArray[np.uint8]:
    """A camera frame through perception's calibration as one top-down picture of the grid.

    For ``overhead.png`` and the overlay; ``resolution`` is the edge map's cell [m].
    """
    # imported here: the run's graph imports this module, the perception kernels need not
    from ispace_perception.top_down import top_down_picture

    return top_down_picture(frame, str(calibration), world.width, world.height, resolution)


@lru_cache(maxsize=4)
def _array(path: str) -> CameraArray:
    """The calibration at ``path``, read once per run."""
    return load_calibration(path)
