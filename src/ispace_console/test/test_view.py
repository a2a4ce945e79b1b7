"""The view from a camera frame: JPEG forwarded untouched, raw encoded, an array fused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from ispace_common.camera_array import grid_views, write_calibration
from ispace_common.image_codec import decode_bgr, encode_jpeg
from ispace_console.goals import GridModel
from ispace_console.view import frame_converter


def picture(h: int, w: int) -> np.ndarray:
    img = np.zeros((h, w, 3), np.uint8)
    img[:, : w // 2] = (0, 0, 200)  # left half red, right half black
    return img


def test_one_cameras_jpeg_is_sent_as_it_came() -> None:
    jpeg = encode_jpeg(picture(24, 32), 90)
    raw, convert = frame_converter(jpeg, None, '', None)  # type: ignore[misc]
    assert raw is jpeg and convert is None


def test_raw_frames_are_encoded_to_jpeg() -> None:
    img = picture(24, 32)
    raw, convert = frame_converter(img, lambda a: a, '', None)  # type: ignore[misc]
    assert convert is not None
    out = decode_bgr(convert(raw))
    assert out.shape == img.shape and abs(int(out[12, 4, 2]) - 200) < 20 and out[12, 28].max() < 20


def test_a_camera_arrays_tiles_become_one_picture_of_the_grid(tmp_path: Path) -> None:
    array = grid_views(4.0, 3.0, 2, 1, width_px=160, height_px=240, overlap=0.2)
    path = tmp_path / 'cameras.yaml'
    write_calibration(path, array)
    w, h = array.tiled_size
    tiled = np.zeros((h, w, 3), np.uint8)
    tiled[:] = (0, 200, 0)  # every view green
    model = GridModel(width=160, height=120, resolution=0.025)
    assert frame_converter(encode_jpeg(tiled, 90), None, str(path), None) is None  # no grid yet
    raw, convert = frame_converter(encode_jpeg(tiled, 90), None, str(path), model)  # type: ignore[misc]
    assert convert is not None
    out = decode_bgr(convert(raw))
    assert out.shape == (120, 160, 3)
    assert abs(int(np.median(out[..., 1])) - 200) < 20
