"""Parse `tmux capture-pane -p -e` output into cells (char, fg, bg) and into a picture."""
from __future__ import annotations

import re

import numpy as np

_SGR = re.compile(r"\x1b\[([0-9;]*)m")
_OTHER = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def _xterm256(n: int) -> tuple[int, int, int]:
    if n < 16:
        base = [(0, 0, 0), (205, 0, 0), (0, 205, 0), (205, 205, 0), (0, 0, 238), (205, 0, 205), (0, 205, 205),
                (229, 229, 229), (127, 127, 127), (255, 0, 0), (0, 255, 0), (255, 255, 0), (92, 92, 255),
                (255, 0, 255), (0, 255, 255), (255, 255, 255)]
        return base[n]
    if n < 232:
        n -= 16
        lv = [0, 95, 135, 175, 215, 255]
        return lv[n // 36], lv[(n // 6) % 6], lv[n % 6]
    g = 8 + 10 * (n - 232)
    return g, g, g


def parse(text: str) -> list[list[tuple[str, tuple | None, tuple | None]]]:
    rows = []
    for line in text.split("\n"):
        fg = bg = None
        cells = []
        pos = 0
        while pos < len(line):
            m = _SGR.match(line, pos)
            if m:
                codes = [int(c) if c else 0 for c in m.group(1).split(";")] if m.group(1) else [0]
                i = 0
                while i < len(codes):
                    c = codes[i]
                    if c == 0:
                        fg = bg = None
                    elif c == 39:
                        fg = None
                    elif c == 49:
                        bg = None
                    elif c in (38, 48) and i + 1 < len(codes):
                        if codes[i + 1] == 2:
                            col = tuple(codes[i + 2:i + 5])
                            i += 4
                        else:
                            col = _xterm256(codes[i + 2])
                            i += 2
                        if c == 38:
                            fg = col
                        else:
                            bg = col
                    elif 30 <= c <= 37:
                        fg = _xterm256(c - 30)
                    elif 40 <= c <= 47:
                        bg = _xterm256(c - 40)
                    i += 1
                pos = m.end()
                continue
            m = _OTHER.match(line, pos)
            if m:
                pos = m.end()
                continue
            cells.append((line[pos], fg, bg))
            pos += 1
        rows.append(cells)
    return rows


def picture(rows, width: int | None = None) -> np.ndarray:
    """Half-block picture: 1 x 2 pixels per cell (text cells: background with a dot of fg)."""
    width = width or max(len(r) for r in rows)
    img = np.zeros((2 * len(rows), width, 3), np.uint8)
    for y, row in enumerate(rows):
        for x, (ch, fg, bg) in enumerate(row[:width]):
            f = fg or (200, 200, 200)
            b = bg or (0, 0, 0)
            if ch == "\u2580":
                img[2 * y, x], img[2 * y + 1, x] = f, b
            elif ch == " ":
                img[2 * y, x] = img[2 * y + 1, x] = b
            else:
                img[2 * y, x] = img[2 * y + 1, x] = f
    return img


def count_colour(rows, rgb, tol: int = 12) -> int:
    n = 0
    for row in rows:
        for _, fg, bg in row:
            for c in (fg, bg):
                if c is not None and sum(abs(a - b) for a, b in zip(c, rgb)) <= tol:
                    n += 1
    return n
