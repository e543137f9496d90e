"""docs/img/tui.png: the labelling terminal UI as a user sees it, captured from a real terminal.

    python tools/screenshot_tui.py [--world worlds/lot.json] [--cols 120] [--rows 40] [-o docs/img/tui.png]
    python tools/screenshot_tui.py --from-ansi screen.ansi -o tui.png    # render a saved capture

Runs `chungus-bullet label WORLD --annotator terminal` (with the project's .venv/bin/python;
--repo / --python to change them) in a detached tmux of the given size with COLORTERM=truecolor, waits for
the first label request, takes `tmux capture-pane -e -p` (the screen with its colour escapes),
presses q, and draws every cell as a PNG: background, foreground, half blocks as coloured
rectangles, text in DejaVu Sans Mono. Needs tmux and Pillow (not project dependencies: run it
with any Python that has Pillow). The session is written to a temporary folder.
"""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FONT = "/usr/share/fonts/truetype/dejavu/DejaVuSansMono.ttf"
FONT_BOLD = "/usr/share/fonts/truetype/dejavu/DejaVuSansMono-Bold.ttf"
DEFAULT_FG, DEFAULT_BG = (216, 216, 216), (24, 24, 28)
SGR = re.compile(r"\x1b\[([0-9;]*)m")
# block elements as filled fractions of the cell: (x0, y0, x1, y1)
BLOCKS = {"\u2580": (0, 0, 1, .5), "\u2584": (0, .5, 1, 1), "\u2588": (0, 0, 1, 1),
          "\u258c": (0, 0, .5, 1), "\u2590": (.5, 0, 1, 1)}
SHADES = {"\u2591": .25, "\u2592": .5, "\u2593": .75}


def xterm256(n: int) -> tuple[int, int, int]:
    if n < 16:
        return [(0, 0, 0), (205, 0, 0), (0, 205, 0), (205, 205, 0), (0, 0, 238), (205, 0, 205), (0, 205, 205),
                (229, 229, 229), (127, 127, 127), (255, 0, 0), (0, 255, 0), (255, 255, 0), (92, 92, 255),
                (255, 0, 255), (0, 255, 255), (255, 255, 255)][n]
    if n < 232:
        lv = [0, 95, 135, 175, 215, 255]
        return lv[(n - 16) // 36], lv[(n - 16) // 6 % 6], lv[(n - 16) % 6]
    return (8 + 10 * (n - 232),) * 3


def parse(text: str):
    """Rows of cells (char, fg, bg, bold) from `capture-pane -e -p` output; None = default colour."""
    rows = []
    for line in text.split("\n"):
        fg = bg = None
        bold = reverse = False
        cells, pos = [], 0
        while pos < len(line):
            m = SGR.match(line, pos)
            if m:
                codes = [int(c) if c else 0 for c in m.group(1).split(";")] if m.group(1) else [0]
                i = 0
                while i < len(codes):
                    c = codes[i]
                    if c == 0:
                        fg = bg = None
                        bold = reverse = False
                    elif c == 1:
                        bold = True
                    elif c == 22:
                        bold = False
                    elif c == 7:
                        reverse = True
                    elif c == 27:
                        reverse = False
                    elif c in (39, 49):
                        fg, bg = (None, bg) if c == 39 else (fg, None)
                    elif c in (38, 48) and i + 1 < len(codes):
                        if codes[i + 1] == 2:
                            col, i = tuple(codes[i + 2:i + 5]), i + 4
                        else:
                            col, i = xterm256(codes[i + 2]), i + 2
                        fg, bg = (col, bg) if c == 38 else (fg, col)
                    elif 30 <= c <= 37 or 90 <= c <= 97:
                        fg = xterm256(c - 30 if c < 90 else c - 82)
                    elif 40 <= c <= 47 or 100 <= c <= 107:
                        bg = xterm256(c - 40 if c < 100 else c - 92)
                    i += 1
                pos = m.end()
                continue
            f, b = fg or DEFAULT_FG, bg or DEFAULT_BG
            cells.append((line[pos], *((b, f) if reverse else (f, b)), bold))
            pos += 1
        rows.append(cells)
    return rows


def render(text: str, cols: int, rows: int, out: Path, cw: int = 9, ch: int = 18, size: int = 15) -> None:
    from PIL import Image, ImageDraw, ImageFont
    fonts = {False: ImageFont.truetype(FONT, size), True: ImageFont.truetype(FONT_BOLD, size)}
    img = Image.new("RGB", (cols * cw, rows * ch), DEFAULT_BG)
    draw = ImageDraw.Draw(img)
    for r, cells in enumerate(parse(text)[:rows]):
        for c, (char, fg, bg, bold) in enumerate(cells[:cols]):
            x, y = c * cw, r * ch
            draw.rectangle((x, y, x + cw - 1, y + ch - 1), fill=bg)
            if char in BLOCKS:
                x0, y0, x1, y1 = BLOCKS[char]
                draw.rectangle((x + x0 * cw, y + y0 * ch, x + x1 * cw - 1, y + y1 * ch - 1), fill=fg)
            elif char in SHADES:
                a = SHADES[char]
                draw.rectangle((x, y, x + cw - 1, y + ch - 1),
                               fill=tuple(round(a * f + (1 - a) * b) for f, b in zip(fg, bg)))
            elif char != " ":
                draw.text((x + cw / 2, y + ch / 2), char, fill=fg, font=fonts[bold], anchor="mm")
    img.save(out, optimize=True)


def capture(world: str, cols: int, rows: int, python: str, repo: Path = ROOT, timeout: float = 120.0) -> str:
    if shutil.which("tmux") is None:
        sys.exit("error: tmux not installed")
    sock = f"tuishot-{uuid.uuid4().hex[:8]}"
    tmux = ["tmux", "-L", sock]
    with tempfile.TemporaryDirectory() as tmp:
        cmd = (f"cd {repo} && env OMP_NUM_THREADS=1 COLORTERM=truecolor TERM=xterm-256color {python} -m "
               f"chungus_bullet.cli label {world} --annotator terminal --session {tmp}/session; sleep 30")
        subprocess.run([*tmux, "new-session", "-d", "-s", "ui", "-x", str(cols), "-y", str(rows), cmd], check=True)
        subprocess.run([*tmux, "set-option", "-t", "ui", "window-size", "manual"], check=True)
        try:
            deadline = time.monotonic() + timeout
            while "pair 1/" not in subprocess.run([*tmux, "capture-pane", "-p", "-t", "ui"], capture_output=True,
                                                  text=True).stdout:
                if time.monotonic() > deadline:
                    sys.exit("error: the label request never appeared")
                time.sleep(0.5)
            time.sleep(1.0)                      # let the first frame settle
            text = subprocess.run([*tmux, "capture-pane", "-e", "-p", "-N", "-t", "ui"], capture_output=True,
                                  text=True, check=True).stdout
            subprocess.run([*tmux, "send-keys", "-t", "ui", "q"], check=True)
            time.sleep(2.0)                      # q saves and quits
        finally:
            subprocess.run([*tmux, "kill-server"], capture_output=True)
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="worlds/lot.json")
    ap.add_argument("--cols", type=int, default=120)
    ap.add_argument("--rows", type=int, default=40)
    ap.add_argument("--repo", type=Path, default=ROOT, help="checkout whose label command runs")
    ap.add_argument("--python", help="runs the label command (default: REPO/.venv/bin/python)")
    ap.add_argument("--from-ansi", type=Path, help="render this saved capture instead of running the UI")
    ap.add_argument("--save-ansi", type=Path, help="also write the capture here")
    ap.add_argument("-o", "--out", type=Path, default=ROOT / "docs" / "img" / "tui.png")
    a = ap.parse_args()
    python = a.python or str(a.repo / ".venv" / "bin" / "python")
    text = a.from_ansi.read_text() if a.from_ansi else capture(a.world, a.cols, a.rows, python, a.repo)
    if a.save_ansi:
        a.save_ansi.write_text(text)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    render(text, a.cols, a.rows, a.out)
    print(f"{a.out}: {a.out.stat().st_size // 1024} KB")


if __name__ == "__main__":
    main()
