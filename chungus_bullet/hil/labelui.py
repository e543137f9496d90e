"""The labelling screen's state and drawing (LabelUI): the pairs of one image, the answer of each,
the crosshairs, the legend and status lines, the help overlay and the saved-image PNG. The
prompt_toolkit application around it is hil/tui.py."""
from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from ..labels import PairLabel, relation_from_values
from .asks import SKIP, Reason, counted
from .termimage import (
    LABEL_COLOURS,
    ROLE_CHARS,
    Crosshair,
    annotate_png,
    fit_cells,
    grid_fragments,
    overlay_prediction,
    render_cells,
    roles,
    traversability_colours,
)

MIN_COLS = 40     # smallest terminal that shows an image worth labelling
MIN_ROWS = 12
LABEL_ORDER = (-1, 0, 1)
LABEL_TEXT = {-1: "1 is more traversable", 0: "equal", 1: "2 is more traversable"}
HELP = "1/2/= label  Enter ok  s skip  n new  u undo  p overlay  ? help  q quit"
HELP_MANUAL = "arrows/hjkl move  Tab switch  1/2/= label  Enter ok  s skip  n new  u undo  p overlay  ? help  q quit"
HELP_TEXT = (  # the `?` overlay
    "Which crosshair is on ground the robot can drive over more easily?",
    "",
    "  1        crosshair 1 is more traversable",
    "  2        crosshair 2 is more traversable",
    "  = or e   they are equally traversable",
    "  space, left / right   step through those three answers",
    "  Enter    confirm the answer (the answer starts as the network's guess)",
    "  s        skip this pair: you cannot tell (no label is saved)",
    "  n        new points for this pair: both are useless (sky, glare, a mask missed them)",
    "  u        undo the last confirmed pair of this image (an earlier image's labels are final:",
    "           the head has learned them)",
    "  p        show the network's prediction over the image",
    "  q        save every confirmed label and quit (resume later)",
    "  manual mode: arrows or h/j/k/l move the active crosshair (H/J/K/L: faster), Tab switches",
    "  --ascii: R Y G C B M a strongly coloured cell (red, yellow/brown, green, cyan, blue, magenta),",
    "           | / \\ _ an edge, .:-~*#%&@ dark to light",
    "",
    "  press ? again to go back to the image",
)
STEP_PX = 4       # manual mode: display pixels per key press (x4 with H/J/K/L)
DISPLAY_MAX = 1280  # [px] longest side of the copy the terminal draws an image from: a 4000x3000
                    # photo is shown letterboxed at its aspect, never stretched, and every crosshair
                    # and label stays in the original image's pixels (the saved PNG is full size)


def display_scale(h: int, w: int) -> float:
    """Factor from an image's pixels to its display copy's (at most 1: small images are drawn as they are)."""
    return min(1.0, DISPLAY_MAX / max(h, w))


def _letterbox(rows: list, c: int, r: int, width: int, height: int) -> list:
    """The (r rows x c cells) picture centred in a block of width x height cells."""
    pad_l = (width - c) // 2
    body = [[("", " " * pad_l), *row, ("", " " * (width - c - pad_l))] for row in rows]
    blank = [("", " " * width)]
    top = (height - len(body)) // 2
    return [blank] * top + body + [blank] * (height - top - len(body))



def _fmt_elapsed(s: float) -> str:
    m, s = divmod(max(0.0, s), 60)
    return f"{int(m):02d}:{s:04.1f}"


# why the robot asked (PairRequest.reason) -> (the status line's words, a short form for narrow
# terminals); a novel image, the paper's trigger, needs no words
ASK_REASONS = {r.value: (r.words, r.short) for r in Reason if r is not Reason.NOVEL}


class LabelUI:
    """State and drawing of one labelling run (the pairs of one novel image)."""

    def __init__(self, requests: Sequence, on_confirm=None, on_undo=None, mode: str = "truecolor",
                 show_image: str | os.PathLike | None = None, session_started: float | None = None,
                 clock: Callable[[], float] = time.monotonic):
        if not requests:
            raise ValueError("no pair requests to label")
        self.requests = list(requests)
        self.on_confirm = on_confirm
        self.on_undo = on_undo
        self.mode = mode
        self.show_image = Path(show_image) if show_image else None
        self.clock = clock
        self.started = clock()
        self.session_started = session_started if session_started is not None else self.started
        self.i = 0
        self.t = [int(r.predicted_t) for r in self.requests]
        self.touched = [False] * len(self.requests)       # label set by a key (manual: stop following the prediction)
        self.pos = [[[int(r.xa), int(r.ya)], [int(r.xb), int(r.yb)]] for r in self.requests]
        self.active = 0
        self.overlay = False
        self.help = False
        self.confirmed: list[tuple[int, PairLabel]] = []     # (pair, label or SKIP)
        self.shown_at = self.started
        self.message = ""
        self.version = 0
        self.result: list[PairLabel] | None = None
        self._cache_key = None
        self._cache_lines: list = []
        self._scaled: dict = {}
        self.arrangement = ("left", "right")     # where the cross pair's two images are drawn
        self.write_png()

    # -- state helpers ------------------------------------------------------------------------
    @property
    def req(self):
        return self.requests[self.i]

    @property
    def manual(self) -> bool:
        return self.req.strategy == "manual"

    def changed(self, message: str = "") -> None:
        self.version += 1
        self.message = message
        self.write_png()

    def set_label(self, t: int) -> None:
        self.t[self.i] = int(t)
        self.touched[self.i] = True
        self.changed()

    def cycle(self, step: int) -> None:
        k = LABEL_ORDER.index(self.t[self.i])
        self.set_label(LABEL_ORDER[(k + step) % 3])

    def _predicted(self) -> int | None:
        r = self.req
        if r.pred_a is None or r.pred_b is None:
            return None
        (xa, ya), (xb, yb) = self.pos[self.i]
        return relation_from_values(float(r.pred_a[ya, xa]), float(r.pred_b[yb, xb]))

    def move(self, dx: int, dy: int) -> None:
        """Move the active crosshair by (dx, dy) display pixels (original pixels for an image drawn
        at its own size; more of them for one drawn smaller, so a key press moves it as far on screen)."""
        r = self.req
        rgb = r.rgb_a if self.active == 0 else r.rgb_b
        h, w = rgb.shape[:2]
        k = 1.0 / display_scale(h, w)
        dx, dy = int(round(dx * k)), int(round(dy * k))
        p = self.pos[self.i][self.active]
        p[0] = int(min(max(p[0] + dx, 0), w - 1))
        p[1] = int(min(max(p[1] + dy, 0), h - 1))
        if not self.touched[self.i]:
            pt = self._predicted()
            if pt is not None:
                self.t[self.i] = pt
        self.changed()

    def switch(self) -> None:
        self.active = 1 - self.active
        self.changed()

    def toggle_help(self) -> None:
        self.help = not self.help
        self.changed()

    def skip(self) -> bool:
        """No label for the current pair ("can't tell"); True when every pair is done."""
        return self._advance(SKIP, self.clock(), "skipped")

    def redraw(self) -> None:
        """`n`: both points useless - a fresh pair of points for this pair (the learner draws it)."""
        fresh = getattr(self.req, "redraw", None)
        if fresh is None:
            self.changed("this pair cannot be drawn again: s skips it")
            return
        r = self.requests[self.i] = fresh()
        self.t[self.i] = int(r.predicted_t)
        self.touched[self.i] = False
        self.pos[self.i] = [[int(r.xa), int(r.ya)], [int(r.xb), int(r.yb)]]
        self.active = 0
        self.changed(f"new points for pair {r.index + 1}")

    def toggle_overlay(self) -> None:
        self.overlay = not self.overlay
        self.changed("prediction overlay on" if self.overlay else "prediction overlay off")

    def _on_sky(self) -> int | None:
        r = self.req
        for k, valid in enumerate((r.valid_a, r.valid_b)):
            if valid is not None:
                x, y = self.pos[self.i][k]
                if not valid[y, x]:
                    return k + 1
        return None

    def confirm(self) -> bool:
        """Confirm the current pair; True when every pair is done."""
        if self.manual:
            bad = self._on_sky()
            if bad is not None:
                self.changed(f"crosshair {bad} is on the sky or the border: move it first")
                return False
        r = self.req
        (xa, ya), (xb, yb) = self.pos[self.i]
        label = r.label(self.t[self.i], xa, ya, xb, yb)
        now = self.clock()
        if self.on_confirm is not None:
            self.on_confirm(r, label, now - self.shown_at)
        return self._advance(label, now, "saved")

    def _advance(self, answer, now: float, said: str) -> bool:
        """Record this pair's answer (a label or SKIP) and open the next pair; True when done."""
        index = self.req.index
        self.confirmed.append((self.i, answer))
        self.shown_at = now
        if self.i + 1 >= len(self.requests):
            self.result = [lab for _, lab in self.confirmed]
            return True
        self.i += 1
        self.active = 0
        self.changed(f"{said} pair {index + 1}")
        return False

    def undo(self) -> None:
        if not self.confirmed:
            self.changed("nothing to undo on this image yet (earlier images' labels are final)")
            return
        k, label = self.confirmed.pop()
        self.i = k
        if isinstance(label, PairLabel):
            if self.on_undo is not None:
                self.on_undo(self.requests[k], label)
            self.t[k] = label.t
            self.pos[k] = [[label.xa, label.ya], [label.xb, label.yb]]
        self.active = 0
        self.shown_at = self.clock()
        self.changed(f"undone: pair {self.requests[k].index + 1} is open again")

    # -- drawing ------------------------------------------------------------------------------
    def crosshairs(self) -> tuple[Crosshair, Crosshair]:
        ra, rb = roles(self.t[self.i])
        (xa, ya), (xb, yb) = self.pos[self.i]
        manual = self.manual
        return (Crosshair(xa, ya, ra, 1, manual and self.active == 0),
                Crosshair(xb, yb, rb, 2, manual and self.active == 1))

    def _picture(self, which: int) -> tuple[np.ndarray, float]:
        """(the display copy of image a or b, with the prediction over it when `p` is on; its scale)."""
        r = self.req
        rgb = r.rgb_a if which == 0 else r.rgb_b
        pred = r.pred_a if which == 0 else r.pred_b
        sc = display_scale(*rgb.shape[:2])
        over = self.overlay and pred is not None
        key = (id(rgb), id(pred) if over else None)
        out = self._scaled.get(key)
        if out is None:
            if len(self._scaled) > 8:
                self._scaled.clear()
            small = rgb
            if sc < 1.0:
                size = (max(1, round(rgb.shape[1] * sc)), max(1, round(rgb.shape[0] * sc)))
                small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
            if over:
                p = pred if sc == 1.0 else cv2.resize(np.asarray(pred, np.float32), (small.shape[1], small.shape[0]),
                                                      interpolation=cv2.INTER_LINEAR)
                small = overlay_prediction(small, p)
            out = self._scaled[key] = np.ascontiguousarray(small)
        return out, sc

    @staticmethod
    def _at(ch: Crosshair, sc: float) -> Crosshair:
        """A crosshair where it is drawn on a display copy of scale `sc`."""
        return Crosshair(ch.x * sc, ch.y * sc, ch.role, ch.number, ch.active) if sc != 1.0 else ch

    def image_lines(self, width: int, height: int) -> list:
        key = (width, height, self.version, self.i)
        if key == self._cache_key:
            return self._cache_lines
        lines = self._render_image(width, height)
        self._cache_key, self._cache_lines = key, lines
        return lines

    def _render_image(self, width: int, height: int) -> list:
        if self.help:
            rows = [("class:help", line[:width].ljust(width)) for line in HELP_TEXT]
            top = max(0, (height - len(rows)) // 2)
            return ([[("", " " * width)]] * top + [[r] for r in rows[:height]]
                    + [[("", " " * width)]] * max(0, height - top - len(rows)))
        if width < MIN_COLS or height < MIN_ROWS - 3:
            msg = f"terminal too small ({width}x{height + 3}); need {MIN_COLS}x{MIN_ROWS}: enlarge it, or use --show-image"
            out = []
            for row in range(height):
                text = msg[row * width:(row + 1) * width] if row * width < len(msg) else ""
                out.append([("class:warning", text.ljust(width))])
            return out
        r = self.req
        cha, chb = self.crosshairs()
        blank = [("", " " * width)]
        if r.intra:
            pa, sa = self._picture(0)
            c, rr = fit_cells(pa.shape[1], pa.shape[0], width, height)
            grid = render_cells(pa, c, rr, self.mode, [self._at(cha, sa), self._at(chb, sa)])
            return _letterbox(grid_fragments(grid), c, rr, width, height)
        # a cross pair: each image fitted at its own aspect into its half (never stretched to the other's)
        (pa, sa), (pb, sb) = self._picture(0), self._picture(1)
        sw, sh = (width - 2) // 2, height                 # side by side: two slots, two columns apart
        tw, th = width, (height - 1) // 2                 # stacked: two slots, a row apart
        side = [fit_cells(p.shape[1], p.shape[0], sw, sh) for p in (pa, pb)]
        stack = [fit_cells(p.shape[1], p.shape[0], tw, th) for p in (pa, pb)]
        by_side = sum(c * q for c, q in side) >= sum(c * q for c, q in stack)
        self.arrangement = ("left", "right") if by_side else ("top", "bottom")
        (ca, ra), (cb, rb) = side if by_side else stack
        ga = grid_fragments(render_cells(pa, ca, ra, self.mode, [self._at(cha, sa)]))
        gb = grid_fragments(render_cells(pb, cb, rb, self.mode, [self._at(chb, sb)]))
        if by_side:
            rows_ = max(ra, rb)
            la, lb = _letterbox(ga, ca, ra, sw, rows_), _letterbox(gb, cb, rb, sw, rows_)
            rest = width - 2 * sw - 2
            body = [[*a, ("", "  "), *b, ("", " " * rest)] for a, b in zip(la, lb)]
        else:
            body = _letterbox(ga, ca, ra, tw, ra) + [blank] + _letterbox(gb, cb, rb, tw, rb)
        top = (height - len(body)) // 2
        return [blank] * top + body + [blank] * (height - top - len(body))

    def legend_fragments(self, width: int = 200) -> list:
        """Colour key (ASCII: character key), the current label and the last message; with the
        prediction overlay on, its colour scale instead of the key."""
        short = width < 110
        names = (("more", "more" if short else "more traversable"), ("less", "less" if short else "less traversable"),
                 ("equal", "equal"))
        frags = []
        if self.overlay:
            frags.append(("", " predicted 0 " if short else " predicted traversability 0 "))
            if self.mode == "ascii":        # the overlay's colours come out as hue letters (termimage)
                frags.append(("", "R Y G"))
            else:
                for v in np.linspace(0.0, 1.0, 8):
                    frags.append(("fg:#{:02x}{:02x}{:02x}".format(*(int(c) for c in traversability_colours(
                        np.array([[v]]))[0, 0])), "\u2588"))
            frags.append(("", " 1"))
            names = ()
        for role, text in names:
            if self.mode == "ascii":
                frags.append(("", f" {ROLE_CHARS[role]} {text}"))
            else:
                frags += [("fg:#{:02x}{:02x}{:02x}".format(*LABEL_COLOURS[role]), " \u25a0"), ("", f" {text}")]
        whose = "" if self.touched[self.i] else (" (network's guess)" if not short else " (guess)")
        frags += [("", " | answer: " if not short else " | "), ("class:label", LABEL_TEXT[self.t[self.i]]),
                  ("", whose)]
        if self.message:
            frags += [("", "  "), ("class:message", self.message)]
        return frags

    def header_text(self, width: int = 200) -> str:
        """The ask's context line (image n of N, labels so far, sim time, why), in fewer words when narrow."""
        text = self._live_count(self.req.context)
        if len(text) <= width:
            return text
        for r in Reason:                                    # "why: novel: unlike every ..." -> "why: novel"
            text = text.replace(r.words, r.short)
        for long, short in ((" so far", ""), ("sim time ", "t "), ("why: ", "")):
            if len(text) <= width:
                break
            text = text.replace(long, short)
        return text[:width]

    def _live_count(self, context: str) -> str:
        """The context's "N labels so far", counting the pairs confirmed on this image."""
        before = getattr(self.req, "labels_before", None)
        if before is None:
            return context
        n = before + sum(1 for _, lab in self.confirmed if isinstance(lab, PairLabel))
        parts = context.split(" | ")
        for k, part in enumerate(parts):
            if part.endswith(" so far") and part.split(" ", 1)[0].isdigit():
                parts[k] = f"{counted(n, 'label')} so far"
        return " | ".join(parts)

    def status_text(self, width: int = 200) -> str:
        """Pair i/n, kind, strategy, elapsed time and help; shortened to fit `width` columns."""
        r = self.req
        now = self.clock()
        mv = f" moving {self.active + 1} |" if self.manual else ""
        help_ = HELP_MANUAL if self.manual else HELP
        kind = "intra" if r.intra else (f"cross: {self.arrangement[0]} new {r.image_a}, "
                                        f"{self.arrangement[1]} labelled {r.image_b}")
        why, short = ASK_REASONS.get(r.reason, ("", "")) if r.intra else ("", "")
        side = "intra" if r.intra else "cross"
        parts = [f" pair {r.index + 1}/{r.total} {kind} | {r.strategy}{why and ' | ' + why} | "
                 f"{now - self.shown_at:4.1f} s on it (session {_fmt_elapsed(now - self.session_started)}) |{mv} {help_}",
                 f" pair {r.index + 1}/{r.total} {side} {r.strategy}{short and ' | ' + short} "
                 f"{now - self.shown_at:.0f}s |{mv} {help_}",
                 f" pair {r.index + 1}/{r.total} {side} {r.strategy} "
                 f"{now - self.shown_at:.0f}s |{mv} {help_}",
                 f" {r.index + 1}/{r.total} {now - self.shown_at:.0f}s |{mv} {help_}"]
        for text in parts:
            if len(text) <= width:
                return text
        return parts[-1][:width]

    def _full(self, which: int) -> np.ndarray:
        """Image a or b at its own size (the saved PNG), with the prediction over it when `p` is on."""
        r = self.req
        rgb = r.rgb_a if which == 0 else r.rgb_b
        pred = r.pred_a if which == 0 else r.pred_b
        if not (self.overlay and pred is not None):
            return rgb
        key = ("full", id(rgb), id(pred))
        out = self._scaled.get(key)
        if out is None:
            if len(self._scaled) > 8:
                self._scaled.clear()
            out = self._scaled[key] = overlay_prediction(rgb, np.asarray(pred, np.float32))
        return out

    def write_png(self) -> None:
        """The saved-image PNG (--show-image): the image at its own size, full resolution (a cross
        pair: both at the taller one's height, each at its own aspect)."""
        if self.show_image is None:
            return
        from .session import atomic_write_bytes
        r = self.req
        cha, chb = self.crosshairs()
        status = f"pair {r.index + 1}/{r.total} | {LABEL_TEXT[self.t[self.i]]}"
        pa, pb = self._full(0), self._full(1)
        if r.intra:
            png = annotate_png([pa], [[cha, chb]], status, overlay=self.overlay)
        else:
            # the two images at one height (each at its own aspect), so a small one is not lost beside a big one
            hh = max(pa.shape[0], pb.shape[0])
            tiles, chs = [], []
            for p, ch in ((pa, cha), (pb, chb)):
                f = hh / p.shape[0]
                if f != 1.0:
                    p = cv2.resize(p, (max(1, round(p.shape[1] * f)), hh),
                                   interpolation=cv2.INTER_AREA if f < 1 else cv2.INTER_LINEAR)
                tiles.append(p)
                chs.append([self._at(ch, f)])
            png = annotate_png(tiles, chs, status, overlay=self.overlay)
        ok, buf = cv2.imencode(".png", cv2.cvtColor(png, cv2.COLOR_RGB2BGR))
        if ok:
            self.show_image.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(self.show_image, buf.tobytes())
