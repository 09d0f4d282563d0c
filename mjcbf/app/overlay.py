"""2-D overlays on rendered video frames: labels, values, gauges, colour bars, shaded regions.

Drawn with Pillow on the RGB frame after MuJoCo has rasterized the scene, so text stays sharp at
any resolution and costs ~1 ms a frame. World points are placed with the camera MuJoCo used for
the frame (``project``), so a region drawn here sits on the scene it describes.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

RGB = tuple[int, int, int]

#: colours with contrast on the videos' backgrounds
WHITE: RGB = (245, 245, 245)
GOOD: RGB = (90, 200, 110)
BAD: RGB = (235, 80, 70)
WARN: RGB = (245, 190, 60)
PANEL_BG = (20, 22, 28, 170)  # translucent dark box behind text


#: colour bars drawn so far: (id of the map, width, height) -> (the map, its image)
_GRADIENTS: dict[tuple[int, int, int], tuple[Any, Image.Image]] = {}


def _gradient(cmap: Any, width: int, height: int) -> Image.Image:
    """A vertical RGBA gradient of ``cmap``, its top row the map's end (1.0), bottom its start
    (one image per colour bar and size, pasted each frame; colour maps are not hashable, the
    map is kept beside its image so that its id stays its own)."""
    key = (id(cmap), width, height)
    hit = _GRADIENTS.get(key)
    if hit is not None and hit[0] is cmap:
        return hit[1]
    rows = (np.asarray(cmap(np.linspace(1.0, 0.0, height)))[:, :3] * 255).astype(np.uint8)
    rgba = np.empty((height, width, 4), dtype=np.uint8)
    rgba[:, :, :3] = rows[:, None, :]
    rgba[:, :, 3] = 255
    if len(_GRADIENTS) > 32:
        _GRADIENTS.clear()
    image = Image.fromarray(rgba, "RGBA")
    _GRADIENTS[key] = (cmap, image)
    return image


@functools.lru_cache(maxsize=8)
def font(size: int) -> Any:
    """Pillow's scalable default font at ``size`` px (a bitmap font where FreeType is missing)."""
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


_MEASURE = ImageDraw.Draw(Image.new("RGBA", (1, 1)))


@functools.lru_cache(maxsize=4096)
def text_box(text: str, size: int) -> tuple[int, int, int, int]:
    """The bounding box (x0, y0, x1, y1) [px] of ``text`` drawn at (0, 0) in ``font(size)``:
    a video's labels repeat every frame, so they are measured once."""
    x0, y0, x1, y1 = _MEASURE.textbbox((0, 0), text, font=font(size))
    return int(x0), int(y0), int(x1), int(y1)


@functools.lru_cache(maxsize=2048)
def text_mask(text: str, size: int) -> tuple[Any, int, int]:
    """``text`` in ``font(size)`` as a grey-level mask and its offset (x0, y0) [px] from the
    drawing point: a label repeated every frame is rasterized once."""
    x0, y0, x1, y1 = text_box(text, size)
    mask = Image.new("L", (max(1, x1 - x0), max(1, y1 - y0)), 0)
    ImageDraw.Draw(mask).text((-x0, -y0), text, font=font(size), fill=255)
    return mask, x0, y0


class Canvas:
    """Drawing on one RGB frame (H, W, 3) uint8, in place (``finish`` writes it back)."""

    def __init__(self, frame: np.ndarray) -> None:
        self.frame = frame
        self.height, self.width = frame.shape[:2]
        self.layer = Image.new("RGBA", (self.width, self.height), (0, 0, 0, 0))
        self.draw = ImageDraw.Draw(self.layer)
        self.scale = max(0.6, self.height / 480.0)  # text grows with the frame
        #: (x0, y0, x1, y1) [px] of everything drawn: only these regions are composited
        self._boxes: list[tuple[float, float, float, float]] = []

    def _drawn(self, x0: float, y0: float, x1: float, y1: float, grow: float = 2) -> None:
        self._boxes.append((x0 - grow, y0 - grow, x1 + grow, y1 + grow))

    def px(self, size: float) -> int:
        return max(8, int(round(size * self.scale)))

    def text_block(
        self,
        x: int,
        y: int,
        lines: Sequence[tuple[str, RGB]],
        size: int = 15,
        anchor: str = "top",
    ) -> tuple[int, int, int, int]:
        """Lines of text on a translucent box with its top-left corner at (x, y) [px] (its
        bottom-left corner for ``anchor="bottom"``); returns the box (x0, y0, x1, y1)."""
        px = self.px(size)
        pad, gap = self.px(6), self.px(3)
        widths, heights = [], []
        for text, _ in lines:
            x0, y0, x1, y1 = text_box(text, px)
            widths.append(x1 - x0)
            heights.append(y1 - y0)
        line_h = max(heights, default=0)
        height = len(lines) * (line_h + gap) + pad
        if anchor == "bottom":
            y -= height
        box = (x, y, x + max(widths, default=0) + 2 * pad, y + height)
        self._drawn(*box, grow=2 + line_h)  # glyphs may reach past their bounding boxes
        self.draw.rectangle(box, fill=PANEL_BG)
        for k, (text, color) in enumerate(lines):
            self._stamp(x + pad, y + pad + k * (line_h + gap), text, px, color)
        return box

    def _stamp(self, x: float, y: float, text: str, px: int, color: Any) -> None:
        """``text`` at (x, y) [px] in ``font(px)``, from its cached mask."""
        mask, x0, y0 = text_mask(text, px)
        self.draw.bitmap((int(round(x)) + x0, int(round(y)) + y0), mask, fill=tuple(color))

    def gauge(
        self,
        x: int,
        y: int,
        w: int,
        h: int,
        value: float,
        threshold: float,
        top: float,
        label: str,
        ticks: bool = True,
    ) -> None:
        """A horizontal bar of ``value`` on [0, top] with the ``threshold`` marked: green above
        it, red below; with ``ticks``, its scale under it (0, the threshold, ``top``)."""
        self._drawn(x, y - self.px(17), x + w + self.px(120), y + h + self.px(20))
        self.draw.rectangle((x, y, x + w, y + h), fill=(255, 255, 255, 40), outline=WHITE)
        frac = float(np.clip(value / top, 0.0, 1.0)) if top > 0 and np.isfinite(value) else 0.0
        color = GOOD if value >= threshold else BAD
        self.draw.rectangle((x, y, x + int(frac * w), y + h), fill=(*color, 230))
        tx = x + int(np.clip(threshold / top, 0.0, 1.0) * w) if top > 0 else x
        self.draw.line((tx, y - self.px(3), tx, y + h + self.px(3)), fill=WHITE, width=2)
        if ticks:  # the label beside the bar: above it, the threshold's mark would cross it
            self._drawn(x, y, x + w + self.px(8) + text_box(label, self.px(13))[2], y + h)
            self._stamp(x + w + self.px(8), y - self.px(2), label, self.px(13), WHITE)
        else:
            self._stamp(x, y - self.px(17), label, self.px(13), WHITE)
        if not ticks or top <= 0:
            return
        marks = [(0.0, "0"), (threshold, f"{threshold:.2g}"), (top, f"{top:.2g}")]
        right_edge = -np.inf
        for value_at, text in marks:
            px = x + int(np.clip(value_at / top, 0.0, 1.0) * w)
            x0, _, x1, _ = text_box(text, self.px(11))
            left = min(max(px - (x1 - x0) // 2, x), x + w - (x1 - x0))
            if left <= right_edge + self.px(4):  # would run into the previous number
                continue
            self.draw.line((px, y + h, px, y + h + self.px(4)), fill=WHITE, width=1)
            self._stamp(left, y + h + self.px(5), text, self.px(11), WHITE)
            right_edge = left + (x1 - x0)

    def colorbar(
        self, x: int, y: int, w: int, h: int, lo: float, hi: float, cmap: Any, label: str
    ) -> None:
        """A vertical colour bar for values lo..hi (top = hi), labelled at both ends."""
        self._drawn(x - self.px(4), y - self.px(22), x + w + self.px(80), y + h + self.px(12))
        self.layer.paste(_gradient(cmap, w + 1, max(2, h)), (x, y))
        self.draw.rectangle((x, y, x + w, y + h), outline=WHITE)
        px = self.px(12)
        self._stamp(x + w + self.px(4), y - self.px(6), f"{hi:+.2f}", px, WHITE)
        self._stamp(x + w + self.px(4), y + h - self.px(8), f"{lo:+.2f}", px, WHITE)
        self._stamp(x, y - self.px(22), label, px, WHITE)

    def polygon(self, points: np.ndarray, fill: tuple[int, int, int, int]) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.size:
            (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
            self._drawn(x0, y0, x1, y1)
        self.draw.polygon([tuple(p) for p in pts], fill=fill)

    def rectangle(self, box: Sequence[float], fill: Any, outline: Any = None) -> None:
        self._drawn(box[0], box[1], box[2], box[3])
        self.draw.rectangle(tuple(box), fill=fill, outline=outline)

    def line(self, points: Sequence[tuple[float, float]], fill: Any, width: int = 2) -> None:
        pts = np.asarray(points, dtype=float)
        (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
        self._drawn(x0, y0, x1, y1, grow=2 + width)
        self.draw.line(list(points), fill=fill, width=width)

    def text(self, xy: tuple[float, float], text: str, size: int = 13, fill: Any = WHITE) -> None:
        px = self.px(size)
        x0, y0, x1, y1 = text_box(text, px)
        self._drawn(xy[0] + x0, xy[1] + y0, xy[0] + x1, xy[1] + y1, grow=2 + px)
        self._stamp(xy[0], xy[1], text, px, fill)

    def shade(self, mask: np.ndarray, color: RGB, alpha: int) -> None:
        """Tint the pixels where ``mask`` (H, W) is true."""
        rows, cols = np.nonzero(np.any(mask, axis=1))[0], np.nonzero(np.any(mask, axis=0))[0]
        if not rows.size:
            return
        self._drawn(cols[0], rows[0], cols[-1] + 1, rows[-1] + 1)
        tint = np.zeros((self.height, self.width, 4), dtype=np.uint8)
        tint[mask] = (*color, alpha)
        self.layer = Image.alpha_composite(self.layer, Image.fromarray(tint, "RGBA"))
        self.draw = ImageDraw.Draw(self.layer)

    def finish(self) -> np.ndarray:
        """The frame with everything drawn (also written into the array given). Only the
        regions drawn on are composited: elsewhere the layer is transparent, and compositing a
        whole frame costs more than drawing on it."""
        for x0, y0, x1, y1 in _merged(self._boxes, self.width, self.height):
            region = Image.fromarray(self.frame[y0:y1, x0:x1]).convert("RGBA")
            done = Image.alpha_composite(region, self.layer.crop((x0, y0, x1, y1)))
            self.frame[y0:y1, x0:x1] = np.asarray(done.convert("RGB"))
        self._boxes.clear()
        return self.frame


def _merged(
    boxes: list[tuple[float, float, float, float]], width: int, height: int
) -> list[tuple[int, int, int, int]]:
    """Integer boxes clipped to the frame, overlapping ones merged, so that no pixel is
    composited twice."""
    out: list[list[int]] = []
    for b in boxes:
        box = [
            max(0, int(np.floor(b[0]))),
            max(0, int(np.floor(b[1]))),
            min(width, int(np.ceil(b[2]))),
            min(height, int(np.ceil(b[3]))),
        ]
        if box[0] >= box[2] or box[1] >= box[3]:
            continue
        merged = True
        while merged:
            merged = False
            for other in out:
                if (
                    box[0] < other[2]
                    and other[0] < box[2]
                    and box[1] < other[3]
                    and other[1] < box[3]
                ):
                    out.remove(other)
                    box = [min(box[0], other[0]), min(box[1], other[1]),
                           max(box[2], other[2]), max(box[3], other[3])]  # fmt: skip
                    merged = True
                    break
        out.append(box)
    return [(b[0], b[1], b[2], b[3]) for b in out]


def project(camera: Any, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel coordinates (N, 2) of world points (N, 3) seen by MuJoCo's GL camera ``camera``
    (``scene.camera[0]`` after ``mjv_updateScene``), perspective or orthographic; rows behind
    the camera come out as NaN."""
    pos = np.asarray(camera.pos, dtype=float)
    fwd = np.asarray(camera.forward, dtype=float)
    up = np.asarray(camera.up, dtype=float)
    right = np.cross(fwd, up)
    rel = np.asarray(points, dtype=float) - pos
    depth = rel @ fwd
    cx, cy = rel @ right, rel @ up
    near = float(camera.frustum_near)
    bottom, top = float(camera.frustum_bottom), float(camera.frustum_top)
    # mjr_render sets the frustum's half-width from the viewport's aspect ratio
    half_w = 0.5 * width / height * (top - bottom)
    center = float(camera.frustum_center)
    if camera.orthographic:
        sx, sy = cx, cy
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            sx = np.where(depth > 0, cx * near / depth, np.nan)
            sy = np.where(depth > 0, cy * near / depth, np.nan)
    u = (sx - (center - half_w)) / (2 * half_w) * width
    v = (top - sy) / (top - bottom) * height
    return np.column_stack([u, v])
