"""Frames from a real camera: a V4L2 device index, a video file, an image folder or a URL.

No ROS imports. ``open_source`` picks the reader from the ``source`` string; each reader's
``read()`` returns the next BGR frame or ``None`` when there is none (yet).
"""

from __future__ import annotations

from pathlib import Path
from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff', '.ppm', '.pgm')


class FolderSource:
    """The images of a folder in name order, looping at the end when ``loop`` is set."""

    def __init__(self, folder: Path, *, loop: bool = True) -> None:
        self.files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise ValueError(f'no images ({", ".join(IMAGE_SUFFIXES)}) in {folder}')
        self.loop, self.index = loop, 0

    def read(self) -> NDArray[np.uint8] | None:
        """The next image, or None at the end of the folder when not looping."""
        if self.index >= len(self.files):
            if not self.loop:
                return None
            self.index = 0
        frame = cv2.imread(str(self.files[self.index]), cv2.IMREAD_COLOR)
        self.index += 1
        return cast('NDArray[np.uint8] | None', frame)  # IMREAD_COLOR: 8-bit BGR

    def release(self) -> None:
        """Nothing to release: the files are read one at a time."""


class CaptureSource:
    """A cv2.VideoCapture: device index, video file or stream URL."""

    def __init__(self, source: str | int, *, loop: bool = True) -> None:
        self.source, self.loop = source, loop
        self.capture = cv2.VideoCapture(source)
        if not self.capture.isOpened():
            raise ValueError(f'cv2.VideoCapture cannot open {source!r}')
        self.is_file = isinstance(source, str) and Path(source).is_file()

    def read(self) -> NDArray[np.uint8] | None:
        """The next frame, or None when there is none (yet, or at the end of a file)."""
        ok, frame = self.capture.read()
        if not ok and self.is_file and self.loop:
            self.capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, frame = self.capture.read()
        return cast('NDArray[np.uint8]', frame) if ok else None  # VideoCapture gives 8-bit BGR

    def release(self) -> None:
        """Close the device, file or stream."""
        self.capture.release()


def open_source(source: str, *, loop: bool = True) -> FolderSource | CaptureSource:
    """A reader for ``source``: digits = V4L2 device index, a folder, a file, or a URL.

    :raises ValueError: when it cannot be opened.
    """
    if source.isdigit():
        return CaptureSource(int(source), loop=loop)
    path = Path(source)
    if path.is_dir():
        return FolderSource(path, loop=loop)
    if '://' not in source and not path.exists():
        raise ValueError(f'camera source {source!r}: no such file, folder or device')
    return CaptureSource(source, loop=loop)
