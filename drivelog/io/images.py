"""JPEG encode and decode, and frames at model size (docs/spec.md §4).

Model-size frames are ``C x H x W`` uint8 RGB, cameras stacked along channels. When a source
image is exactly 2, 4 or 8 times the model size, OpenCV decodes it straight to that size in the DCT
(``IMREAD_REDUCED_COLOR_*``): 672x376 -> 84x47 at about 2.3x the speed of a full decode plus an
area resize, mean difference 0.25/255. Other sizes decode fully and resize with INTER_AREA.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Final

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

_REDUCED_FLAGS: Final = {
    2: "IMREAD_REDUCED_COLOR_2",
    4: "IMREAD_REDUCED_COLOR_4",
    8: "IMREAD_REDUCED_COLOR_8",
}


class ImageDecodeError(ValueError):
    """Bytes that are not a decodable image."""


def encode_jpeg(image_bgr: np.ndarray, quality: int) -> bytes:
    """Encode an HxWx3 uint8 BGR image as baseline JPEG."""
    import cv2

    ok, buffer = cv2.imencode(".jpg", image_bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ImageDecodeError("OpenCV could not encode the image as JPEG")
    return bytes(buffer)


def decode_bgr(data: bytes) -> np.ndarray:
    """Decode a JPEG or PNG to HxWx3 uint8 BGR at full size."""
    import cv2

    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise ImageDecodeError("not a decodable image")
    return image


def jpeg_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a JPEG's SOF marker without decoding, or None if not found."""
    i = 2
    n = len(data)
    if n < 4 or data[0] != 0xFF or data[1] != 0xD8:
        return None
    while i + 9 < n:
        if data[i] != 0xFF:
            i += 1
            continue
        marker = data[i + 1]
        if marker in (0xC0, 0xC1, 0xC2):
            height = (data[i + 5] << 8) | data[i + 6]
            width = (data[i + 7] << 8) | data[i + 8]
            return width, height
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        i += 2 + ((data[i + 2] << 8) | data[i + 3])
    return None


def decode_model_size(
    data: bytes,
    height: int,
    width: int,
    *,
    source_size: tuple[int, int] | None = None,
    reduced: bool = True,
) -> np.ndarray:
    """Decode one image to ``height x width x 3`` uint8 RGB.

    ``source_size`` (width, height) lets the caller skip parsing the JPEG header per frame.
    ``reduced=False`` forces a full decode + INTER_AREA (the naive way, kept for benchmarks).
    """
    import cv2

    size = source_size or jpeg_size(data)
    buffer = np.frombuffer(data, dtype=np.uint8)
    image = None
    if reduced and size is not None:
        src_w, src_h = size
        for factor, flag in _REDUCED_FLAGS.items():
            if src_w == width * factor and src_h == height * factor:
                image = cv2.imdecode(buffer, getattr(cv2, flag))
                break
    if image is None:
        image = cv2.imdecode(buffer, cv2.IMREAD_COLOR)
        if image is None:
            raise ImageDecodeError("not a decodable image")
        if image.shape[0] != height or image.shape[1] != width:
            image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
    if image is None or image.shape[:2] != (height, width):
        raise ImageDecodeError("not a decodable image")
    return image[:, :, ::-1]


def stack_cameras(images_rgb: Sequence[np.ndarray], out: np.ndarray | None = None) -> np.ndarray:
    """Stack per-camera HxWx3 RGB images into one ``3*len x H x W`` uint8 frame (camera-major)."""
    h, w = images_rgb[0].shape[:2]
    if out is None:
        out = np.empty((3 * len(images_rgb), h, w), dtype=np.uint8)
    for k, image in enumerate(images_rgb):
        out[3 * k : 3 * k + 3] = image.transpose(2, 0, 1)
    return out


def frame_to_model_size(
    images: Sequence[bytes],
    height: int,
    width: int,
    *,
    source_size: tuple[int, int] | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """One frame (one encoded image per camera, in channel order) to ``C x H x W`` uint8."""
    decoded = [decode_model_size(d, height, width, source_size=source_size) for d in images]
    return stack_cameras(decoded, out)
