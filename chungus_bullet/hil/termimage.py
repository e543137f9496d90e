"""Images as terminal cells: 24-bit colour half blocks, 256 colours, or a plain-ASCII ramp.

Half-block modes draw two image rows per terminal row with ``▀``: foreground = the top pixel,
background = the bottom pixel (a terminal cell is about twice as tall as wide, so the pixels come
out square). 256-colour mode is the same picture; prompt_toolkit maps each ``#rrggbb`` to the
nearest xterm-256 colour when the application runs at ``ColorDepth.DEPTH_8_BIT``. ASCII mode
writes one character per cell and no colour at all: a strongly coloured cell by its hue
(``HUE_CHARS``: R red, Y orange/yellow/brown, G green, C cyan, B blue, M magenta), an edge of
the picture by its direction (``| / \\ _``), the rest by a luminance ramp - so a brown box or a
red barrel on a grey road stays apart from it although their brightness is the same.

Crosshairs are drawn into the scaled picture: coloured arms (colour = the pixel's role in the
current label, see ``LABEL_COLOURS``) with an outline that contrasts with what is under them (black
on light ground, white on dark or on the arms' own colour, e.g. a red crosshair on a red curb), a
gap at the centre so the labelled pixel itself stays visible, and the crosshair's number (1 or 2)
beside it. In ASCII mode the arms are drawn with the role's character (``ROLE_CHARS``) so the
label reads without colour.

Everything here is pure numpy + strings: ``render_cells`` returns a ``CellGrid`` and
``grid_fragments`` turns it into prompt_toolkit ``(style, text)`` fragments per row.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MODES = ("truecolor", "256", "ascii")
HALF_BLOCK = "\u2580"   # ▀ upper half block
ASCII_RAMP = " .:-~*#%&@"

# role of a pixel in the current label: "more" / "less" traversable than the other, or "equal"
LABEL_COLOURS = {"more": (40, 220, 40), "less": (235, 40, 40), "equal": (250, 210, 0)}
ROLE_CHARS = {"more": "+", "less": "x", "equal": "="}
OUTLINE = (0, 0, 0)
OUTLINE_LIGHT = (255, 255, 255)
# ASCII mode: (hue upper bound in degrees, character) for cells of saturation >= ASCII_SAT
HUE_CHARS = ((20, "R"), (70, "Y"), (170, "G"), (200, "C"), (260, "B"), (335, "M"), (360, "R"))
ASCII_SAT = 0.35        # a cell this saturated (HSV S) and ...
ASCII_VAL = 0.2         # ... this bright is drawn by its hue
ASCII_EDGE = 0.12       # luminance step (0..1, Sobel, per cell) drawn as an edge


def roles(t: int) -> tuple[str, str]:
    """Roles of (first, second) pixel for label t (+1: second more traversable)."""
    if t == 0:
        return "equal", "equal"
    return ("less", "more") if t > 0 else ("more", "less")


@dataclass
class Crosshair:
    x: float            # pixel column in the original image
    y: float            # pixel row in the original image
    role: str           # "more" | "less" | "equal"
    number: int         # 1 or 2 (first / second pixel of the pair)
    active: bool = False  # manual mode: the crosshair the keys move


@dataclass
class CellGrid:
    chars: np.ndarray            # (R, C) '<U1'
    fg: np.ndarray | None        # (R, C, 3) uint8, None in ASCII mode
    bg: np.ndarray | None        # (R, C, 3) uint8, None in ASCII mode

    @property
    def shape(self) -> tuple[int, int]:
        return self.chars.shape


def fit_cells(img_w: int, img_h: int, cols: int, rows: int) -> tuple[int, int]:
    """Largest (cols, rows) of cells showing the whole image at its aspect ratio.

    A cell is one pixel wide and two pixels tall in every mode (half blocks split it in two
    square pixels; an ASCII cell stands for a 1x2 patch)."""
    if cols <= 0 or rows <= 0:
        return 0, 0
    scale = min(cols / img_w, 2.0 * rows / img_h)
    c = max(1, min(cols, int(round(img_w * scale))))
    r = max(1, min(rows, int(round(img_h * scale / 2.0))))
    return c, r


def traversability_colours(trav: np.ndarray) -> np.ndarray:
    """(H, W) in [0, 1] -> (H, W, 3) uint8, red (0) -> yellow -> green (1)."""
    t = np.clip(np.nan_to_num(trav.astype(np.float32)), 0.0, 1.0)
    r = np.clip(2.0 * (1.0 - t), 0, 1)
    g = np.clip(2.0 * t, 0, 1)
    return (np.stack([r, g, np.zeros_like(t)], axis=-1) * 255).astype(np.uint8)


def overlay_prediction(rgb: np.ndarray, trav: np.ndarray, weight: float = 0.55) -> np.ndarray:
    """Blend the predicted traversability (red..green) over the image."""
    col = traversability_colours(trav)
    out = rgb.astype(np.float32) * (1 - weight) + col.astype(np.float32) * weight
    return out.astype(np.uint8)


def _arm_length(size_px: int) -> int:
    return max(2, int(round(size_px / 28)))


def outline_for(img: np.ndarray, cx: int, cy: int, arm: int, colour) -> tuple[int, int, int]:
    """The outline colour that stands out around a crosshair at (cx, cy): black on light ground,
    white on dark ground or on ground of the arms' own colour (a red crosshair on a red curb)."""
    h, w = img.shape[:2]
    patch = img[max(0, cy - arm):min(h, cy + arm + 1), max(0, cx - arm):min(w, cx + arm + 1)]
    if patch.size == 0:
        return OUTLINE
    mean = patch.reshape(-1, 3).astype(np.float32).mean(axis=0)
    lum = float(0.299 * mean[0] + 0.587 * mean[1] + 0.114 * mean[2]) / 255.0
    near = float(np.abs(mean - np.asarray(colour, np.float32)).max()) < 90.0     # the arms' own colour
    return OUTLINE_LIGHT if lum < 0.45 or near else OUTLINE


def _draw_cross_pixels(img: np.ndarray, cx: int, cy: int, colour, arm: int, gap: int = 1, thick: int = 1) -> None:
    """Draw a crosshair (outlined in a contrasting colour, open centre; arms `thick` pixels wide)
    into an RGB uint8 image in place."""
    h, w = img.shape[:2]
    segs = [((cx - arm, cy), (cx - gap - 1, cy)), ((cx + gap + 1, cy), (cx + arm, cy)),
            ((cx, cy - arm), (cx, cy - gap - 1)), ((cx, cy + gap + 1), (cx, cy + arm))]
    edge = outline_for(img, cx, cy, arm, colour)
    for p, q in segs:
        cv2.line(img, p, q, edge, thick + (2 if min(h, w) >= 60 else 1), lineType=cv2.LINE_8)
    for p, q in segs:
        cv2.line(img, p, q, tuple(int(c) for c in colour), thick, lineType=cv2.LINE_8)


def ascii_chars(rgb: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """(rows, cols) characters for `rgb`: hue letters where the colour is strong, edge strokes where
    the brightness steps, a luminance ramp elsewhere (module docstring)."""
    small = cv2.resize(rgb, (cols, rows), interpolation=cv2.INTER_AREA)
    lum = (0.299 * small[..., 0] + 0.587 * small[..., 1] + 0.114 * small[..., 2]) / 255.0
    idx = np.clip((lum * len(ASCII_RAMP)).astype(int), 0, len(ASCII_RAMP) - 1)
    chars = np.array(list(ASCII_RAMP), dtype="<U1")[idx]
    if rows >= 3 and cols >= 3:
        gx = cv2.Sobel(lum.astype(np.float32), cv2.CV_32F, 1, 0, ksize=3) / 4.0     # a step of d: d
        gy = cv2.Sobel(lum.astype(np.float32), cv2.CV_32F, 0, 1, ksize=3) / 4.0
        mag = np.hypot(gx, gy)
        ang = (np.degrees(np.arctan2(gy, gx)) + 180.0) % 180.0     # the gradient's direction
        stroke = np.select([(ang < 22.5) | (ang >= 157.5), ang < 67.5, ang < 112.5],
                           ["|", "/", "_"], "\\")                  # an edge runs across its gradient (y down)
        edge = mag >= ASCII_EDGE
        chars = np.where(edge, stroke, chars)
    hsv = cv2.cvtColor(small, cv2.COLOR_RGB2HSV_FULL).astype(np.float32)
    hue = hsv[..., 0] * (360.0 / 256.0)
    strong = (hsv[..., 1] / 255.0 >= ASCII_SAT) & (hsv[..., 2] / 255.0 >= ASCII_VAL)
    letters = np.full(chars.shape, "R", dtype="<U1")
    for top, c in reversed(HUE_CHARS):
        letters[hue < top] = c
    return np.where(strong, letters, chars).astype("<U1")


def render_cells(rgb: np.ndarray, cols: int, rows: int, mode: str = "truecolor",
                 crosshairs: list[Crosshair] | tuple = ()) -> CellGrid:
    """Scale `rgb` into exactly (rows, cols) cells (the caller fits the aspect with fit_cells)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    h, w = rgb.shape[:2]
    if mode == "ascii":
        chars = ascii_chars(rgb, cols, rows)
        sx, sy = cols / w, rows / h
        arm = max(1, int(round(cols / 40)))
        for ch in crosshairs:
            cx, cy = int(ch.x * sx), int(ch.y * sy)
            c = ROLE_CHARS[ch.role]
            for dx in range(-2 * arm, 2 * arm + 1):   # cells are ~2x taller than wide
                if dx != 0 and 0 <= cx + dx < cols and 0 <= cy < rows:
                    chars[cy, cx + dx] = c
            for dy in range(-arm, arm + 1):
                if dy != 0 and 0 <= cy + dy < rows and 0 <= cx < cols:
                    chars[cy + dy, cx] = c
            if 0 <= cy < rows and 0 <= cx < cols:
                chars[cy, cx] = "O" if ch.active else "o"
            nx, ny = cx + 2 * arm + 1, cy - 1
            if nx >= cols:                       # at the right edge: the number goes on the left
                nx = cx - 2 * arm - 1
            ny = ny if ny >= 0 else cy + 1
            if 0 <= ny < rows and 0 <= nx < cols:
                chars[ny, nx] = str(ch.number)
        return CellGrid(chars, None, None)

    small = cv2.resize(rgb, (cols, 2 * rows), interpolation=cv2.INTER_AREA)
    small = np.ascontiguousarray(small)
    sx, sy = cols / w, 2 * rows / h
    arm = _arm_length(cols)
    labels_at = []
    for ch in crosshairs:
        cx, cy = int(ch.x * sx), int(ch.y * sy)
        colour = LABEL_COLOURS[ch.role]
        _draw_cross_pixels(small, cx, cy, colour, arm + (1 if ch.active else 0))
        labels_at.append((cy // 2 - (arm + 1) // 2 - 1, cx + arm + 1, ch))
    fg = small[0::2]
    bg = small[1::2]
    chars = np.full((rows, cols), HALF_BLOCK, dtype="<U1")
    fg = fg.copy()
    bg = bg.copy()
    for r, c, ch in labels_at:
        r = min(max(r, 0), rows - 1)
        if c >= cols:                            # at the right edge: the number goes on the left
            c = int(ch.x * sx) - arm - 2
        if 0 <= c < cols:
            chars[r, c] = str(ch.number)
            fg[r, c] = LABEL_COLOURS[ch.role]
            bg[r, c] = OUTLINE
    return CellGrid(chars, fg, bg)


_STYLE_CACHE: dict[int, str] = {}


def _style_for(key: int) -> str:
    s = _STYLE_CACHE.get(key)
    if s is None:
        if len(_STYLE_CACHE) > 200_000:
            _STYLE_CACHE.clear()
        s = f"fg:#{key >> 24:06x} bg:#{key & 0xFFFFFF:06x}"
        _STYLE_CACHE[key] = s
    return s


def grid_fragments(grid: CellGrid, base_style: str = "") -> list[list[tuple[str, str]]]:
    """Per row, prompt_toolkit fragments; neighbouring cells of one style are merged."""
    rows, cols = grid.shape
    out: list[list[tuple[str, str]]] = []
    if grid.fg is None:
        for r in range(rows):
            out.append([(base_style, "".join(grid.chars[r].tolist()))])
        return out
    fg = grid.fg.astype(np.uint64)
    bg = grid.bg.astype(np.uint64)
    key = (((fg[..., 0] << 16) | (fg[..., 1] << 8) | fg[..., 2]) << 24) | ((bg[..., 0] << 16) | (bg[..., 1] << 8) | bg[..., 2])
    for r in range(rows):
        krow = key[r]
        crow = grid.chars[r]
        change = np.flatnonzero(krow[1:] != krow[:-1]) + 1
        starts = [0, *change.tolist()]
        ends = [*change.tolist(), cols]
        klist = krow.tolist()
        if np.all(crow == HALF_BLOCK):
            frags = [(_style_for(klist[s]), HALF_BLOCK * (e - s)) for s, e in zip(starts, ends)]
        else:
            frags = [(_style_for(klist[s]), "".join(crow[s:e].tolist())) for s, e in zip(starts, ends)]
        out.append(frags)
    return out


def grid_to_ansi(grid: CellGrid) -> str:
    """The grid as a string with 24-bit ANSI escapes (for printing outside prompt_toolkit)."""
    lines = []
    rows, cols = grid.shape
    for r in range(rows):
        if grid.fg is None:
            lines.append("".join(grid.chars[r].tolist()))
            continue
        parts = []
        for c in range(cols):
            f, b = grid.fg[r, c], grid.bg[r, c]
            parts.append(f"\x1b[38;2;{f[0]};{f[1]};{f[2]}m\x1b[48;2;{b[0]};{b[1]};{b[2]}m{grid.chars[r, c]}")
        lines.append("".join(parts) + "\x1b[0m")
    return "\n".join(lines)


def annotate_png(images: list[np.ndarray], crosshairs: list[list[Crosshair]], status: str = "",
                 overlay: bool = False) -> np.ndarray:
    """Full-resolution picture for saved-image mode: the image(s) side by side with their
    crosshairs, and a legend strip below (overlay: the prediction's colour bar instead of the
    crosshairs' colour key). Returns RGB uint8."""
    tiles = []
    for img, chs in zip(images, crosshairs):
        tile = np.ascontiguousarray(img.copy())
        arm = max(6, min(tile.shape[1], 2 * tile.shape[0]) // 30)     # a panorama's no bigger than its height's
        th, tw = tile.shape[:2]
        font = max(0.6, min(tw, 2 * th) / 700)
        for ch in chs:
            _draw_cross_pixels(tile, int(round(ch.x)), int(round(ch.y)), LABEL_COLOURS[ch.role], arm,
                               gap=2 + tw // 400, thick=max(2, tw // 320))
            (nw, nh), _ = cv2.getTextSize(str(ch.number), cv2.FONT_HERSHEY_SIMPLEX, font, 3)
            # beside the crosshair, on whichever side keeps the whole number inside the image
            x = int(ch.x) + arm + 3 if int(ch.x) + arm + 3 + nw < tw else int(ch.x) - arm - 3 - nw
            y = int(ch.y) - arm // 2 if int(ch.y) - arm // 2 - nh >= 0 else int(ch.y) + arm // 2 + nh
            for colour, thick in (((0, 0, 0), 3 + int(font)), (LABEL_COLOURS[ch.role], 1 + int(font) // 2)):
                cv2.putText(tile, str(ch.number), (x, y), cv2.FONT_HERSHEY_SIMPLEX, font, colour, thick, cv2.LINE_AA)
        tiles.append(tile)
    h = max(t.shape[0] for t in tiles)
    tiles = [np.pad(t, ((0, h - t.shape[0]), (0, 0), (0, 0))) for t in tiles]
    sep = np.full((h, 4, 3), 255, np.uint8)
    body = tiles[0]
    for t in tiles[1:]:
        body = np.concatenate([body, sep, t], axis=1)
    strip = np.zeros((44, body.shape[1], 3), np.uint8)
    x = 6
    if overlay:                                  # the colour scale of the prediction drawn over the image
        grey = (230, 230, 230)
        cv2.putText(strip, "predicted traversability  0", (x, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.42, grey, 1,
                    cv2.LINE_AA)
        x0, width = x + 200, max(40, min(240, body.shape[1] - x - 230))
        bar = traversability_colours(np.linspace(0.0, 1.0, width)[None, :].repeat(12, axis=0))
        if x0 + width <= strip.shape[1]:
            strip[6:18, x0:x0 + width] = bar
            cv2.putText(strip, "1", (x0 + width + 6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.42, grey, 1, cv2.LINE_AA)
    for role, text in () if overlay else (("more", "more traversable"), ("less", "less traversable"),
                                          ("equal", "equal")):
        cv2.rectangle(strip, (x, 6), (x + 12, 18), LABEL_COLOURS[role], -1)
        cv2.putText(strip, text, (x + 16, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (230, 230, 230), 1, cv2.LINE_AA)
        x += 16 + 8 * len(text) + 14
    if status:
        cv2.putText(strip, status[: body.shape[1] // 7], (6, 37), cv2.FONT_HERSHEY_SIMPLEX, 0.42,
                    (230, 230, 230), 1, cv2.LINE_AA)
    return np.concatenate([body, strip], axis=0)
