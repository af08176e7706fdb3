"""The 2-D overlay of a frame: the text box (top left) and the legend (bottom left), drawn with Pillow.

The legend does not change during a video, so it is drawn once into a colour patch and a coverage mask
and blended into each frame with numpy (a few microseconds a frame).
"""
from __future__ import annotations

import numpy as np

_BACKDROP = 0.45      # frame brightness kept under the text and the legend


def font(size: int):
    from PIL import ImageFont
    try:
        return ImageFont.load_default(size=size)
    except TypeError:      # Pillow < 10.1: only the fixed bitmap font
        return ImageFont.load_default()


def draw_text(img: np.ndarray, lines: list[tuple[str, tuple[int, int, int]]], fnt) -> None:
    """Lines of (text, rgb) in a darkened box at the top left of img (H, W, 3) uint8, in place."""
    from PIL import Image, ImageDraw
    lh = fnt.size + 4
    h = min(img.shape[0], 6 + lh * len(lines))
    w = min(img.shape[1], 12 + max(int(fnt.getlength(s)) for s, _ in lines))
    box = Image.fromarray((img[:h, :w] * _BACKDROP).astype(np.uint8))
    draw = ImageDraw.Draw(box)
    for j, (s, rgb) in enumerate(lines):
        draw.text((6, 3 + j * lh), s, font=fnt, fill=rgb)
    img[:h, :w] = np.asarray(box)


class Legend:
    """A legend of (label, rgba in 0..1, kind) entries, kind "line" (a horizontal swatch) or "drop" (a
    short vertical one), for the bottom left corner of width x height frames."""

    def __init__(self, entries: list[tuple[str, tuple, str]], fnt, width: int, height: int):
        from PIL import Image, ImageDraw
        lh = fnt.size + 4
        sw = 2 * fnt.size                                  # swatch length, px
        lw = max(2, round(height / 160))                   # swatch thickness, px
        w = min(width, 16 + sw + max(int(fnt.getlength(s)) for s, _, _ in entries))
        h = min(height, 6 + lh * len(entries))
        colour = Image.new("RGB", (w, h))
        cover = Image.new("L", (w, h))
        dc, dm = ImageDraw.Draw(colour), ImageDraw.Draw(cover)
        for j, (label, rgba, kind) in enumerate(entries):
            y = 3 + j * lh + lh // 2 - 2
            rgb = tuple(int(255 * c) for c in rgba[:3])
            if kind == "drop":
                box = (6 + sw // 2 - lw // 2, y - lh // 2 + 2, 6 + sw // 2 + lw // 2, y + lh // 2 - 2)
            else:
                box = (6, y - lw // 2, 6 + sw, y + lw // 2)
            for d, fill in ((dc, rgb), (dm, 255)):
                d.rectangle(box, fill=fill)
                d.text((12 + sw, 3 + j * lh), label, font=fnt, fill=(235, 235, 235) if d is dc else 255)
        self.rgb = np.asarray(colour, dtype=np.float32)
        self.alpha = np.asarray(cover, dtype=np.float32)[..., None] / 255.0
        self.rows = slice(height - h, height)
        self.cols = slice(0, w)

    def draw(self, img: np.ndarray) -> None:
        """Blend the legend into img (H, W, 3) uint8 over a darkened backdrop, in place."""
        region = img[self.rows, self.cols].astype(np.float32) * _BACKDROP
        img[self.rows, self.cols] = (region * (1 - self.alpha) + self.rgb * self.alpha).astype(np.uint8)
