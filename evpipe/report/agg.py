"""An Agg canvas whose text drawing does less Python per glyph, for the same pixels.

matplotlib 3.11 draws a string glyph by glyph in Python, and for every glyph it sets the font
size again and builds the glyph transform with numpy (`RendererAgg._draw_text_glyphs_and_boxes`),
though both change only with the font, its size, slant and stretch. `Renderer` sets and builds
them once per run of glyphs that share those and calls the same FreeType and Agg functions in the
same order with the same arguments, so the pixels are identical; the report's text takes about
a quarter less time. Where matplotlib draws text another way (before 3.11), nothing changes.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg, get_hinting_flag

try:
    from matplotlib.ft2font import RenderMode
except ImportError:  # matplotlib < 3.11: its text drawing is one call per string
    RenderMode = None


class Renderer(RendererAgg):
    """`RendererAgg` with the glyph loop described in the module docstring."""

    def _draw_text_glyphs_and_boxes(self, gc, x, y, angle, glyphs, boxes):
        cos, sin = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        rotation = 0x10000 * np.array([[cos, -sin], [sin, cos]])
        flags = get_hinting_flag()
        antialiased = gc.get_antialiased()
        mode = RenderMode.NORMAL if antialiased else RenderMode.MONO
        height = self.height
        top = int(height)
        current = matrix = None
        for font, size, glyph_index, slant, extend, dx, dy in glyphs:  # dy is upwards
            if current != (font, size, slant, extend):
                current = (font, size, slant, extend)
                font.set_size(size, self.dpi)
                matrix = (rotation @ [[extend, extend * slant], [0, 1]]).round().astype(int)
            font._set_transform(matrix, [round(0x40 * (x + dx * cos - dy * sin)),
                                         round(0x40 * (height - y + dx * sin + dy * cos))])
            bitmap = font._render_glyph(glyph_index, flags, mode)
            buffer = bitmap.buffer
            if not antialiased:
                buffer *= 0xff
            self._renderer.draw_text_image(buffer, bitmap.left,
                                           top - bitmap.top + buffer.shape[0], 0, gc)
        if boxes:
            super()._draw_text_glyphs_and_boxes(gc, x, y, angle, (), boxes)


class Canvas(FigureCanvasAgg):
    """`FigureCanvasAgg` drawing with `Renderer` (where matplotlib draws glyphs in Python)."""

    def get_renderer(self):
        if RenderMode is None or not hasattr(RendererAgg, "_draw_text_glyphs_and_boxes"):
            return super().get_renderer()
        key = (*self.get_width_height(physical=True), self.figure.dpi)
        if self._lastKey != key:
            self.renderer = Renderer(*key)
            self._lastKey = key
        return self.renderer
