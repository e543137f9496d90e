"""The terminal labelling app (prompt_toolkit, full screen), one run per novel image.

    app = build_label_app(requests, on_confirm=..., on_undo=..., input=..., output=...)
    labels = app.run()           # list of PairLabel, or None when the person quit

Screen: the image (cross pairs: the new image and the labelled one side by side, or stacked when
that is larger), two crosshairs in the colours of the current label (green = more traversable,
red = less, yellow = equal; ASCII mode: ``+`` / ``x`` / ``=``), a legend line and a status line
(pair i of n, strategy, elapsed time, short help). The label starts from the network's prediction.

Keys (hil/labelui.HELP is what the status line shows, HELP_TEXT what `?` shows):
  1 / 2               that crosshair is more traversable      = or e   equal
  left/right, space   cycle the answer         Enter   confirm     s   skip (no label)
  n                   new points for this pair (both useless)
  u                   undo the last confirmed pair of this image     p   prediction overlay
  ?                   the keys on screen       q, Ctrl-C   save and quit
  manual selection:   arrows or h/j/k/l move the active crosshair (H/J/K/L: 4x faster), Tab switches

The screen's state and drawing are hil/labelui.py (LabelUI); this module is the application.

Saved-image mode (``show_image=PATH``): every prompt also writes a full-resolution PNG with the
crosshairs and the legend to PATH (atomically), for an image viewer next to the terminal.
"""
from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Callable, Sequence

from prompt_toolkit.application import Application
from prompt_toolkit.key_binding import KeyBindings
from prompt_toolkit.layout import HSplit, Layout, Window
from prompt_toolkit.layout.controls import FormattedTextControl, UIContent, UIControl
from prompt_toolkit.output.color_depth import ColorDepth
from prompt_toolkit.styles import Style

from ..errors import UserError
from ..labels import PairLabel
from .labelui import MIN_COLS, MIN_ROWS, STEP_PX, LabelUI

TOO_SMALL = ("terminal too small ({cols}x{rows}; need at least {mc}x{mr}): enlarge it, use --show-image PATH "
             "to view the image in an image viewer, or --annotator oracle|replay for a scripted session")
NOT_A_TERMINAL = ("the terminal annotator needs an interactive terminal (at least {mc}x{mr}); use --show-image "
                  "PATH to view the image in an image viewer, or --annotator oracle|replay for a scripted session")


def resolve_mode(mode: str = "auto") -> str:
    """auto -> truecolor | 256 | ascii from the environment ($COLORTERM, $TERM, $NO_COLOR)."""
    if mode in ("truecolor", "256", "ascii"):
        return mode
    if mode in ("24bit", "24-bit"):
        return "truecolor"
    if mode != "auto":
        raise UserError(f"unknown display mode {mode!r}; choose auto, truecolor, 256 or ascii")
    if os.environ.get("NO_COLOR"):
        return "ascii"
    term = os.environ.get("TERM", "")
    if term in ("", "dumb"):
        return "ascii"
    if os.environ.get("COLORTERM", "").lower() in ("truecolor", "24bit"):
        return "truecolor"
    return "256"


def check_terminal(stdin=None, stdout=None) -> None:
    """Raise UserError (exit 2) unless stdin/stdout are a terminal of at least MIN_COLS x MIN_ROWS."""
    stdin = stdin or sys.stdin
    stdout = stdout or sys.stdout
    try:
        tty = stdin.isatty() and stdout.isatty()
    except (AttributeError, ValueError):
        tty = False
    if not tty:
        raise UserError(NOT_A_TERMINAL.format(mc=MIN_COLS, mr=MIN_ROWS))
    try:
        size = os.get_terminal_size(stdout.fileno())
        cols, rows = size.columns, size.lines
    except (OSError, ValueError, AttributeError):
        cols, rows = shutil.get_terminal_size((0, 0))
    if cols < MIN_COLS or rows < MIN_ROWS:
        raise UserError(TOO_SMALL.format(cols=cols, rows=rows, mc=MIN_COLS, mr=MIN_ROWS))


class _ImageControl(UIControl):
    def __init__(self, ui: LabelUI):
        self.ui = ui

    def create_content(self, width: int, height: int) -> UIContent:
        lines = self.ui.image_lines(width, height)
        return UIContent(get_line=lambda i: lines[i] if i < len(lines) else [], line_count=len(lines),
                         show_cursor=False)

    def is_focusable(self) -> bool:
        return True


COLOR_DEPTHS = {"truecolor": ColorDepth.DEPTH_24_BIT, "256": ColorDepth.DEPTH_8_BIT, "ascii": ColorDepth.DEPTH_1_BIT}


def build_label_app(requests: Sequence, *, on_confirm=None, on_undo=None, mode: str = "truecolor",
                    show_image=None, input=None, output=None, session_started: float | None = None,
                    clock: Callable[[], float] = time.monotonic, refresh_interval: float | None = 0.5) -> Application:
    """The labelling app for the pairs of one image. `app.run()` returns the labels or None (quit)."""
    mode = resolve_mode(mode)
    ui = LabelUI(requests, on_confirm, on_undo, mode, show_image, session_started, clock)

    # layout
    image_window = Window(content=_ImageControl(ui), wrap_lines=False)
    out_ref: list = []           # the app's output, once the app exists (its size is the width)

    def _width() -> int:
        try:
            return out_ref[0].get_size().columns
        except Exception:
            return 80

    legend = Window(FormattedTextControl(lambda: ui.legend_fragments(_width())), height=1, style="class:legend")
    def _status():
        return [("class:status", ui.status_text(_width()))]

    status = Window(FormattedTextControl(_status), height=1, style="class:status")
    header = Window(FormattedTextControl(lambda: [("class:header", ui.header_text(_width()))]), height=1,
                    style="class:header")
    layout = Layout(HSplit([header, image_window, legend, status]), focused_element=image_window)

    kb = _key_bindings(ui)
    style = Style.from_dict({
        "status": "reverse",
        "legend": "",
        "label": "bold",
        "help": "",
        "header": "bold",
        "message": "italic",
        "warning": "bold",
    })
    app = Application(layout=layout, key_bindings=kb, style=style, full_screen=True, input=input, output=output,
                      color_depth=COLOR_DEPTHS[mode], refresh_interval=refresh_interval, mouse_support=False)
    out_ref.append(app.output)
    app.label_ui = ui
    return app


def _key_bindings(ui: LabelUI) -> KeyBindings:
    """The labelling keys (README, "Keys"), each a LabelUI action."""
    kb = KeyBindings()
    manual = lambda: ui.manual
    not_manual = lambda: not ui.manual

    @kb.add("left", filter=_Cond(not_manual))
    def _prev(event):
        """Cycle the label backwards."""
        ui.cycle(-1)

    @kb.add("right", filter=_Cond(not_manual))
    def _next(event):
        """Cycle the label forwards."""
        ui.cycle(+1)

    @kb.add(" ")
    def _space(event):
        """Cycle the label forwards."""
        ui.cycle(+1)

    @kb.add("1")
    def _one(event):
        """Crosshair 1 more traversable."""
        ui.set_label(-1)

    @kb.add("2")
    def _two(event):
        """Crosshair 2 more traversable."""
        ui.set_label(1)

    @kb.add("=")
    @kb.add("e")
    def _equal(event):
        """Equally traversable."""
        ui.set_label(0)

    @kb.add("3")
    def _three(event):
        """An old habit: say what the keys are now."""
        ui.changed("3 is not a key: 2 = crosshair 2 is more traversable, = equal")

    @kb.add("s")
    def _skip(event):
        """Skip the pair: no label."""
        if ui.skip():
            event.app.exit(result=ui.result)

    @kb.add("n")
    def _new(event):
        """New points for this pair (both useless)."""
        ui.redraw()

    @kb.add("?")
    def _help(event):
        """Show or hide the key help."""
        ui.toggle_help()

    @kb.add("enter")
    def _confirm(event):
        """Confirm the current label (saved at once)."""
        if ui.confirm():
            event.app.exit(result=ui.result)

    @kb.add("u")
    def _undo(event):
        """Undo the last confirmed label of this image."""
        ui.undo()

    @kb.add("p")
    def _overlay(event):
        """Toggle the prediction overlay."""
        ui.toggle_overlay()

    @kb.add("q")
    @kb.add("c-c")
    def _quit(event):
        """Save and quit (confirmed labels are already on disk)."""
        event.app.exit(result=None)

    _manual_bindings(kb, ui, _Cond(manual))
    return kb


def _manual_bindings(kb: KeyBindings, ui: LabelUI, manual) -> None:
    """Manual mode's keys (`manual`: its filter): move or switch the active crosshair."""
    for keys, (dx, dy) in ((("left",), (-1, 0)), (("right",), (1, 0)), (("up",), (0, -1)), (("down",), (0, 1)),
                           (("h",), (-1, 0)), (("l",), (1, 0)), (("k",), (0, -1)), (("j",), (0, 1)),
                           (("H",), (-4, 0)), (("L",), (4, 0)), (("K",), (0, -4)), (("J",), (0, 4))):
        def _mover(event, dx=dx, dy=dy):
            """Manual mode: move the active crosshair."""
            ui.move(dx * STEP_PX, dy * STEP_PX)
        kb.add(*keys, filter=manual)(_mover)

    @kb.add("tab", filter=manual)
    def _switch(event):
        """Manual mode: switch the active crosshair."""
        ui.switch()



def _Cond(fn):
    from prompt_toolkit.filters import Condition
    return Condition(fn)


def run_label_app(requests: Sequence, *, on_confirm=None, on_undo=None, mode: str = "auto", show_image=None,
                  input=None, output=None, session_started: float | None = None) -> list[PairLabel] | None:
    app = build_label_app(requests, on_confirm=on_confirm, on_undo=on_undo, mode=mode, show_image=show_image,
                          input=input, output=output, session_started=session_started)
    return app.run()
