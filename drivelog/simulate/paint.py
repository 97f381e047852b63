"""Painting primitives for procedural textures: float32 BGR images with values 0..255.

Coordinates are texels (x = column, y = row from the top), floats rounded to the nearest texel and
clipped to the image. Everything random takes a `numpy.random.Generator`, so a texture is a pure
function of its seed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

Color = np.ndarray  # float32 BGR, shape (3,)


def rgb(hex_color: str) -> Color:
    """``"#rrggbb"`` as a float32 BGR colour."""
    value = hex_color.lstrip("#")
    r, g, b = (int(value[k : k + 2], 16) for k in (0, 2, 4))
    return np.array([b, g, r], dtype=np.float32)


def mix(a: Color, b: Color, t: float) -> Color:
    return (a * (1.0 - t) + b * t).astype(np.float32)


def scale(color: Color, factor: float) -> Color:
    return np.clip(color * factor, 0, 255).astype(np.float32)


def jitter(color: Color, rng: np.random.Generator, amount: float) -> Color:
    """The colour with its brightness and each channel moved by up to ``amount`` (fraction)."""
    gains = 1.0 + rng.uniform(-amount, amount) + rng.uniform(-amount / 2, amount / 2, 3)
    return np.clip(color * gains, 0, 255).astype(np.float32)


def canvas(height: int, width: int, color: Color) -> np.ndarray:
    image = np.empty((height, width, 3), dtype=np.float32)
    image[:] = color
    return image


def _box(image: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> tuple[slice, slice]:
    h, w = image.shape[:2]
    c0, c1 = max(round(x0), 0), min(round(x1), w)
    r0, r1 = max(round(y0), 0), min(round(y1), h)
    return slice(r0, max(r0, r1)), slice(c0, max(c0, c1))


def rect(  # noqa: PLR0917 - a box is four numbers
    image: np.ndarray,
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    color: Color,
    alpha: float = 1.0,
) -> None:
    rows, cols = _box(image, x0, y0, x1, y1)
    if alpha >= 1.0:
        image[rows, cols] = color
    else:
        region = image[rows, cols]
        region *= 1.0 - alpha
        region += alpha * color


def outline(  # noqa: PLR0917 - a box is four numbers
    image: np.ndarray,
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    color: Color,
    thickness: float,
) -> None:
    t = thickness
    rect(image, x0, y0, x1, y0 + t, color)
    rect(image, x0, y1 - t, x1, y1, color)
    rect(image, x0, y0, x0 + t, y1, color)
    rect(image, x1 - t, y0, x1, y1, color)


def value_noise(rng: np.random.Generator, height: int, width: int, cell: float) -> np.ndarray:
    """Smooth noise, float32 (height, width), roughly in [-1, 1], features ``cell`` texels wide."""
    import cv2

    if cell <= 0 or height <= 0 or width <= 0:  # a region squeezed to nothing: no features
        return np.zeros((max(height, 0), max(width, 0)), np.float32)
    gh = max(int(height / cell) + 2, 2)
    gw = max(int(width / cell) + 2, 2)
    coarse = rng.standard_normal((gh, gw)).astype(np.float32)
    big = cv2.resize(coarse, (int(gw * cell), int(gh * cell)), interpolation=cv2.INTER_CUBIC)
    return np.ascontiguousarray(big[:height, :width]) * np.float32(0.6)


def add_noise(
    image: np.ndarray,
    rng: np.random.Generator,
    amplitude: float,
    cell: float,
    *,
    color_amplitude: float = 0.0,
) -> None:
    """Brightness noise (multiplicative, +-``amplitude``) and optional per-channel noise."""
    h, w = image.shape[:2]
    noise = value_noise(rng, h, w, cell)
    image *= (1.0 + amplitude * noise)[:, :, None]
    if color_amplitude:
        for channel in range(3):
            image[:, :, channel] *= 1.0 + color_amplitude * value_noise(rng, h, w, cell * 2)


def grain(image: np.ndarray, rng: np.random.Generator, amplitude: float) -> None:
    """Per-texel multiplicative grain."""
    h, w = image.shape[:2]
    image *= (1.0 + amplitude * rng.standard_normal((h, w)).astype(np.float32))[:, :, None]


def speckle(
    image: np.ndarray,
    rng: np.random.Generator,
    density: float,
    colors: Sequence[Color],
) -> None:
    """Scatter single-texel flecks of ``colors`` over ``density`` of the texels."""
    h, w = image.shape[:2]
    count = int(h * w * density)
    ys = rng.integers(0, h, count)
    xs = rng.integers(0, w, count)
    which = rng.integers(0, len(colors), count)
    palette = np.stack(colors)
    image[ys, xs] = palette[which]


def row_gradient(image: np.ndarray, top: float, bottom: float) -> None:
    """Multiply rows by a factor going linearly from ``top`` to ``bottom``."""
    h = image.shape[0]
    image *= np.linspace(top, bottom, h, dtype=np.float32)[:, None, None]


def hlines(
    image: np.ndarray,
    *,
    period: float,
    thickness: float,
    color: Color,
    alpha: float = 1.0,
    offset: float = 0.0,
    x0: float = 0.0,
    x1: float | None = None,
) -> None:
    h, w = image.shape[:2]
    y = offset
    while y < h:
        rect(image, x0, y, w if x1 is None else x1, y + thickness, color, alpha)
        y += period


def vlines(
    image: np.ndarray,
    *,
    period: float,
    thickness: float,
    color: Color,
    alpha: float = 1.0,
    offset: float = 0.0,
    y0: float = 0.0,
    y1: float | None = None,
) -> None:
    h, w = image.shape[:2]
    x = offset
    while x < w:
        rect(image, x, y0, x + thickness, h if y1 is None else y1, color, alpha)
        x += period


def text_block(  # noqa: PLR0917 - a box is four numbers
    image: np.ndarray,
    rng: np.random.Generator,
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    color: Color,
    *,
    line_height: float,
) -> None:
    """Rows of word-like dashes, as text reads from a distance."""
    if x1 - x0 < 2 or y1 - y0 < 1:
        return
    y = y0
    while y + line_height * 0.6 <= y1:
        x = x0
        end = x1 - rng.uniform(0, (x1 - x0) * 0.4)
        while x < end:
            word = rng.uniform(1.5, 5.0) * line_height * 0.5
            rect(image, x, y, min(x + word, end), y + max(line_height * 0.5, 1.0), color)
            x += word + line_height * 0.5
        y += line_height


def circle(image: np.ndarray, cx: float, cy: float, radius: float, color: Color) -> None:
    import cv2

    cv2.circle(
        image,
        (round(cx * 4), round(cy * 4)),
        max(round(radius * 4), 1),
        color.tolist(),
        thickness=-1,
        lineType=cv2.LINE_AA,
        shift=2,
    )


def polygon(image: np.ndarray, points: Sequence[tuple[float, float]], color: Color) -> None:
    import cv2

    pts = np.round(np.asarray(points, dtype=np.float64) * 4).astype(np.int32)
    cv2.fillPoly(image, [pts], color.tolist(), lineType=cv2.LINE_AA, shift=2)


def text(
    image: np.ndarray,
    x: float,
    y: float,
    label: str,
    color: Color,
    *,
    height: float,
    font: int = 0,
) -> None:
    """``label`` with its baseline's left end at (x, y), capitals about ``height`` texels tall.

    OpenCV draws text on 8-bit images only: the text is drawn into an 8-bit coverage mask and
    blended in with the colour (anti-aliased).
    """
    import cv2

    scale = max(height / 22.0, 0.1)
    thickness = max(round(scale * 2.2), 1)
    (tw, th), base = cv2.getTextSize(label, font, scale, thickness)
    pad = thickness + 2
    mask = np.zeros((th + base + 2 * pad, tw + 2 * pad), dtype=np.uint8)
    cv2.putText(mask, label, (pad, pad + th), font, scale, 255, thickness, cv2.LINE_AA)
    top, left = round(y) - th - pad, round(x) - pad
    h, w = image.shape[:2]
    r0, c0 = max(top, 0), max(left, 0)
    r1, c1 = min(top + mask.shape[0], h), min(left + mask.shape[1], w)
    if r1 <= r0 or c1 <= c0:
        return
    alpha = mask[r0 - top : r1 - top, c0 - left : c1 - left].astype(np.float32)[:, :, None] / 255
    region = image[r0:r1, c0:c1]
    region *= 1.0 - alpha
    region += alpha * color


def to_bgr8(image: np.ndarray) -> np.ndarray:
    return np.clip(image + 0.5, 0, 255).astype(np.uint8)


def alpha_canvas(height: int, width: int) -> np.ndarray:
    """A transparent float32 BGRA sprite canvas."""
    return np.zeros((height, width, 4), dtype=np.float32)


def sprite_rect(  # noqa: PLR0917 - a box is four numbers
    image: np.ndarray, x0: float, y0: float, x1: float, y1: float, color: Color
) -> None:
    rows, cols = _box(image, x0, y0, x1, y1)
    image[rows, cols, :3] = color
    image[rows, cols, 3] = 255.0


def sprite_ellipse(  # noqa: PLR0917 - a box is four numbers
    image: np.ndarray, cx: float, cy: float, rx: float, ry: float, color: Color
) -> None:
    import cv2

    bgra = [*color.tolist(), 255.0]
    cv2.ellipse(
        image,
        (round(cx * 4), round(cy * 4)),
        (max(round(rx * 4), 1), max(round(ry * 4), 1)),
        0,
        0,
        360,
        bgra,
        thickness=-1,
        lineType=cv2.LINE_8,
        shift=2,
    )


def sprite_polygon(image: np.ndarray, points: Sequence[tuple[float, float]], color: Color) -> None:
    import cv2

    pts = np.round(np.asarray(points, dtype=np.float64) * 4).astype(np.int32)
    cv2.fillPoly(image, [pts], [*color.tolist(), 255.0], lineType=cv2.LINE_8, shift=2)
