"""``ispace calibrate``: a calibration file for a world's camera (sim) or from a real one's images.

In the sim, nothing in the world is needed beyond its ``camera:``: the command renders the
ChArUco board through that camera (its lens, sensor noise, blur, vignetting and flicker) at
seeded random poses in front of it, then lying on the floor at a free place it chooses, and
calibrates from those frames as it would from a real camera's. With ``--images DIR`` the
frames are a real camera's: every image of DIR is a view of the board, except those whose
name starts with ``floor``: the board lying on the floor at ``--floor-pose``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from ispace_common.calibration import DEFAULT_CELL_SIZE, write_calibration_file
from ispace_sim.world import CameraSpec, World, WorldError, load_world
from numpy.typing import NDArray

from ispace_camera.calibration import BoardSpec, CalibrationFailedError, calibrate
from ispace_camera.perspective import Sheet, render_camera
from ispace_camera.render import RenderConfig

IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff')
SIM_VIEWS = 20  # board poses rendered in the sim


def _sheet(spec: BoardSpec, centre: NDArray[np.float64], rotation: NDArray[np.float64],
           picture: NDArray[np.uint8]) -> Sheet:
    """The board as a sheet: its picture's corners at ``centre`` turned by ``rotation``."""
    w, h = spec.size
    local = np.array([[-w / 2, h / 2, 0], [w / 2, h / 2, 0], [w / 2, -h / 2, 0],
                      [-w / 2, -h / 2, 0]])
    return Sheet(centre + local @ rotation.T, picture)


def _rotation(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    r, _ = cv2.Rodrigues(axis / np.linalg.norm(axis) * angle)
    return np.asarray(r, np.float64)


FloorView = tuple[NDArray[np.uint8], tuple[float, float, float]]
SIM_FLOORS = 4  # places on the floor the sim lays the board at


def sim_frames(world: World, camera: CameraSpec, spec: BoardSpec, *, views: int,
               seed: int) -> tuple[list[NDArray[np.uint8]], list[FloorView]]:
    """Grey frames of the board through the world's camera: ``views`` poses, then on the floor.

    :returns: the views, and the floor frames with the board's pose on the floor (up to
        ``SIM_FLOORS`` free places spread over the floor, at least one).
    """
    rng = np.random.default_rng(seed)
    model = camera.model
    config = RenderConfig(width_px=model.width_px, height_px=model.height_px,
                          noise_std=camera.noise, blur_sigma=camera.blur_px)
    picture = spec.picture()
    margin = 8.0  # [px] the board keeps inside the image

    def fits(sheet: Sheet) -> bool:
        if (model.depth(sheet.corners) <= 0.05).any():
            return False
        uv = model.project(sheet.corners)
        return bool((uv[:, 0] > margin).all() and (uv[:, 0] < model.width_px - margin).all()
                    and (uv[:, 1] > margin).all() and (uv[:, 1] < model.height_px - margin).all())

    def grey(sheet: Sheet) -> NDArray[np.uint8]:
        frame = render_camera(world, camera, {}, config=config, rng=rng, sheets=(sheet,))
        return np.asarray(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY), np.uint8)

    frames: list[NDArray[np.uint8]] = []
    cam = np.array(model.position)
    for _ in range(200 * views):
        if len(frames) == views:
            break
        x, y = rng.uniform(0.2, 0.8) * world.width, rng.uniform(0.2, 0.8) * world.height
        z = rng.uniform(0.1, 0.6) * cam[2]
        centre = np.array([x, y, z])
        # face the camera, then tilt by up to 40 degrees and turn about the view axis
        to_cam = (cam - centre) / np.linalg.norm(cam - centre)
        up = np.array([0.0, 0.0, 1.0])
        face = _rotation(np.cross(up, to_cam), math.acos(float(up @ to_cam))) if (
            np.linalg.norm(np.cross(up, to_cam)) > 1e-9) else np.eye(3)
        tilt = _rotation(np.array([*rng.normal(size=2), 0.0]), math.radians(rng.uniform(5, 40)))
        spin = _rotation(np.array([0.0, 0.0, 1.0]), rng.uniform(-math.pi, math.pi))
        sheet = _sheet(spec, centre, face @ tilt @ spin, picture)
        if fits(sheet):
            frames.append(grey(sheet))
    # on the floor: free places in view, each as far from those taken as it can be
    free = []
    for x in np.linspace(0.15, 0.85, 9) * world.width:
        for y in np.linspace(0.15, 0.85, 9) * world.height:
            sheet = _sheet(spec, np.array([x, y, 0.0]), np.eye(3), picture)
            if fits(sheet) and not _covered(world, sheet):
                free.append((float(x), float(y)))
    if not free:
        raise CalibrationFailedError('no free place on the floor for the board in view')
    look = tuple(model.look_at)
    chosen = [min(free, key=lambda p: math.dist(p, look))]
    while len(chosen) < min(SIM_FLOORS, len(free)):
        chosen.append(max(free, key=lambda p: min(math.dist(p, q) for q in chosen)))
    floors = [(grey(_sheet(spec, np.array([x, y, 0.0]), np.eye(3), picture)), (x, y, 0.0))
              for x, y in chosen]
    return frames, floors


def _covered(world: World, sheet: Sheet) -> bool:
    """Whether an obstacle stands on the board's area (with 5 cm around it)."""
    lo = sheet.corners[:, :2].min(axis=0) - 0.05
    hi = sheet.corners[:, :2].max(axis=0) + 0.05
    for ob in world.obstacles:
        pts = ob.vertices if ob.kind != 'circle' else np.array(
            [[ob.center[0] - ob.radius, ob.center[1] - ob.radius],
             [ob.center[0] + ob.radius, ob.center[1] + ob.radius]])
        if (pts.max(axis=0) >= lo).all() and (pts.min(axis=0) <= hi).all():
            return True
    return False


def _read_images(folder: Path) -> tuple[list[NDArray[np.uint8]], list[NDArray[np.uint8]]]:
    """The views and the floor frames (names starting with ``floor``) of a folder, grey."""
    views: list[NDArray[np.uint8]] = []
    floors: list[NDArray[np.uint8]] = []
    for path in sorted(folder.iterdir()):
        if path.suffix.lower() not in IMAGE_SUFFIXES:
            continue
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise CalibrationFailedError(f'{path}: not an image')
        (floors if path.name.lower().startswith('floor') else views).append(
            np.asarray(image, np.uint8))
    if not floors:
        raise CalibrationFailedError(f'{folder}: no floor image (a file named floor*.png with the '
                                'board lying at --floor-pose)')
    sizes = {im.shape for im in views + floors}
    if len(sizes) != 1:
        raise CalibrationFailedError(f'{folder}: the images have different sizes {sorted(sizes)}')
    return views, floors


def add_command(subparsers: Any) -> None:
    """Add ``ispace calibrate`` to the ``ispace`` parser (entry point ``ispace.commands``)."""
    p = subparsers.add_parser('calibrate', help="a camera's calibration file from a ChArUco "
                                                "board: the sim world's camera or a real one's")
    p.add_argument('--out', type=Path, required=True, metavar='FILE',
                   help='the calibration file (YAML) to write')
    p.add_argument('--overwrite', action='store_true', help='replace FILE if it exists')
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument('--world', metavar='W', help="render the board through this world's "
                                                   'camera: (a packaged name or a file)')
    src.add_argument('--images', type=Path, metavar='DIR',
                     help="a real camera's frames of the board (floor* the one on the floor)")
    p.add_argument('--board', default='charuco:7x5:0.12:0.09:DICT_5X5_100', metavar='SPEC',
                   help='the board: charuco:COLSxROWS:SQUARE:MARKER:DICT (default %(default)s)')
    p.add_argument('--floor-pose', type=float, nargs=3, metavar=('X', 'Y', 'YAW'),
                   help="with --images: the floor board's centre [m] and its rows' direction "
                        '[rad] on the map')
    p.add_argument('--marker-height', type=float, default=None, metavar='M',
                   help="the markers' plane [m] (default: the world's first robot's, else 0.10)")
    p.add_argument('--cell-size', type=float, default=None, metavar='M',
                   help='the floor grid cell [m] (default: workspace width / 320, or 0.0125)')
    p.add_argument('--views', type=int, default=SIM_VIEWS, metavar='N',
                   help='with --world: board poses to render (default %(default)s)')
    p.add_argument('--seed', type=int, default=0, help='with --world: seed of the poses and '
                                                       'the sensor noise (default 0)')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Calibrate and write the file; 0, or 2 with the reason on stderr."""
    out: Path = args.out
    try:
        if out.exists() and not args.overwrite:
            raise CalibrationFailedError(f'{out} exists: give --overwrite to replace it')
        spec = BoardSpec.parse(args.board)
        marker_height, cell = args.marker_height, args.cell_size
        if args.world is not None:
            world = load_world(args.world)
            if world.camera is None:
                raise CalibrationFailedError(f'world {args.world} has no camera: (the ideal '
                                             'top-down camera needs no calibration)')
            if not 3 <= args.views <= 200:
                raise CalibrationFailedError(f'--views {args.views}: expected 3 to 200')
            views, floors = sim_frames(world, world.camera, spec, views=args.views,
                                       seed=args.seed)
            if marker_height is None and world.robots:
                marker_height = world.robots[0].marker_height
            if cell is None:
                cell = world.width / 320
        else:
            if args.floor_pose is None:
                raise CalibrationFailedError('--images needs --floor-pose X Y YAW')
            views, frames = _read_images(args.images)
            pose = (args.floor_pose[0], args.floor_pose[1], args.floor_pose[2])
            floors = [(frames[0], pose)]
            if len(frames) > 1:
                raise CalibrationFailedError(f'{args.images}: {len(frames)} floor images; '
                                        '--floor-pose gives the pose of one')
        if marker_height is None:
            marker_height = 0.10
        if not (0.0 <= marker_height <= 2.0 and math.isfinite(marker_height)):
            raise CalibrationFailedError(f'--marker-height {marker_height}: expected 0 to 2 m')
        cell = DEFAULT_CELL_SIZE if cell is None else cell
        if not (1e-4 <= cell <= 1.0):
            raise CalibrationFailedError(f'--cell-size {cell}: expected 0.0001 to 1 m')
        cal = calibrate(views, floors, spec, marker_height=marker_height, cell_size=cell)
        out.parent.mkdir(parents=True, exist_ok=True)
        write_calibration_file(out, cal)
    except (CalibrationFailedError, WorldError, ValueError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    print(f'{out}: {cal.views} views, RMS reprojection {cal.rms_px:.3f} px, '
          f'{cal.width_px} x {cal.height_px} px')
    return 0
