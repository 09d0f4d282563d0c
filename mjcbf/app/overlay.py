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


@functools.lru_cache(maxsize=8)
def font(size: int) -> Any:
    """Pillow's scalable default font at ``size`` px (a bitmap font where FreeType is missing)."""
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


class Canvas:
    """Drawing on one RGB frame (H, W, 3) uint8, in place (``finish`` writes it back)."""

    def __init__(self, frame: np.ndarray) -> None:
        self.frame = frame
        self.height, self.width = frame.shape[:2]
        self.image = Image.fromarray(frame).convert("RGBA")
        self.layer = Image.new("RGBA", self.image.size, (0, 0, 0, 0))
        self.draw = ImageDraw.Draw(self.layer)
        self.scale = max(0.6, self.height / 480.0)  # text grows with the frame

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
        f = font(self.px(size))
        pad, gap = self.px(6), self.px(3)
        widths, heights = [], []
        for text, _ in lines:
            x0, y0, x1, y1 = self.draw.textbbox((0, 0), text, font=f)
            widths.append(int(x1 - x0))
            heights.append(int(y1 - y0))
        line_h = max(heights, default=0)
        height = len(lines) * (line_h + gap) + pad
        if anchor == "bottom":
            y -= height
        box = (x, y, x + max(widths, default=0) + 2 * pad, y + height)
        self.draw.rectangle(box, fill=PANEL_BG)
        for k, (text, color) in enumerate(lines):
            self.draw.text((x + pad, y + pad + k * (line_h + gap)), text, font=f, fill=color)
        return box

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
    ) -> None:
        """A horizontal bar of ``value`` on [0, top] with the ``threshold`` marked: green above
        it, red below."""
        self.draw.rectangle((x, y, x + w, y + h), fill=(255, 255, 255, 40), outline=WHITE)
        frac = float(np.clip(value / top, 0.0, 1.0)) if top > 0 and np.isfinite(value) else 0.0
        color = GOOD if value >= threshold else BAD
        self.draw.rectangle((x, y, x + int(frac * w), y + h), fill=(*color, 230))
        tx = x + int(np.clip(threshold / top, 0.0, 1.0) * w) if top > 0 else x
        self.draw.line((tx, y - self.px(3), tx, y + h + self.px(3)), fill=WHITE, width=2)
        f = font(self.px(13))
        self.draw.text((x, y - self.px(17)), label, font=f, fill=WHITE)

    def colorbar(
        self, x: int, y: int, w: int, h: int, lo: float, hi: float, cmap: Any, label: str
    ) -> None:
        """A vertical colour bar for values lo..hi (top = hi), labelled at both ends."""
        values = np.linspace(hi, lo, max(2, h))
        colors = (np.asarray(cmap(np.linspace(1.0, 0.0, len(values))))[:, :3] * 255).astype(int)
        for k, c in enumerate(colors):
            self.draw.line((x, y + k, x + w, y + k), fill=(*c.tolist(), 255))
        self.draw.rectangle((x, y, x + w, y + h), outline=WHITE)
        f = font(self.px(12))
        self.draw.text((x + w + self.px(4), y - self.px(6)), f"{hi:+.2f}", font=f, fill=WHITE)
        self.draw.text((x + w + self.px(4), y + h - self.px(8)), f"{lo:+.2f}", font=f, fill=WHITE)
        self.draw.text((x, y - self.px(22)), label, font=f, fill=WHITE)

    def polygon(self, points: np.ndarray, fill: tuple[int, int, int, int]) -> None:
        self.draw.polygon([tuple(p) for p in np.asarray(points, dtype=float)], fill=fill)

    def rectangle(self, box: Sequence[float], fill: Any, outline: Any = None) -> None:
        self.draw.rectangle(tuple(box), fill=fill, outline=outline)

    def line(self, points: Sequence[tuple[float, float]], fill: Any, width: int = 2) -> None:
        self.draw.line(list(points), fill=fill, width=width)

    def text(self, xy: tuple[float, float], text: str, size: int = 13, fill: Any = WHITE) -> None:
        self.draw.text(xy, text, font=font(self.px(size)), fill=fill)

    def shade(self, mask: np.ndarray, color: RGB, alpha: int) -> None:
        """Tint the pixels where ``mask`` (H, W) is true."""
        tint = np.zeros((self.height, self.width, 4), dtype=np.uint8)
        tint[mask] = (*color, alpha)
        self.layer = Image.alpha_composite(self.layer, Image.fromarray(tint, "RGBA"))
        self.draw = ImageDraw.Draw(self.layer)

    def finish(self) -> np.ndarray:
        """The frame with everything drawn (also written into the array given)."""
        out = np.asarray(Image.alpha_composite(self.image, self.layer).convert("RGB"))
        self.frame[...] = out
        return self.frame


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
