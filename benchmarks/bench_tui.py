"""Labelling UI speed: redraw time at 200x60 and key-to-screen latency (medians).

    .venv/bin/python benchmarks/bench_tui.py [--cols 200] [--rows 60] [--runs 30] [--mode truecolor|256|ascii]

The app runs with prompt_toolkit's real VT100 output into a sink (bytes counted, flush times
recorded) at a fixed terminal size, on a noisy 424x240 scene (every cell a different colour:
the worst case for the escape-code output).
- redraw: a full repaint from scratch (renderer reset + image re-render + all escape codes), and
  a label change (crosshair colours: image re-render + the changed cells).
- key-to-screen: the app runs in a thread reading a pipe input; a key is written to the pipe and
  the time until the renderer's next flush reaches the sink is measured.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def noisy_scene(seed=0):
    import cv2
    rng = np.random.default_rng(seed)
    h, w = 240, 424
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[:90] = (120, 170, 230)
    rgb[90:, :150] = (60, 140, 50)
    rgb[90:, 150:300] = (85, 85, 90)
    rgb[90:, 300:] = (150, 140, 120)
    cv2.circle(rgb, (220, 180), 35, (110, 90, 70), -1)
    rgb = np.clip(rgb + rng.normal(0, 12, rgb.shape), 0, 255).astype(np.uint8)
    sky = np.zeros((h, w), bool)
    sky[:90] = True
    return rgb, sky


class Sink:
    encoding = "utf-8"

    def __init__(self):
        self.bytes = 0
        self.pending = 0
        self.flushes: list[tuple[float, int]] = []
        self.event = threading.Event()

    def write(self, data):
        self.pending += len(data)
        return len(data)

    def flush(self):
        if self.pending:
            self.flushes.append((time.perf_counter(), self.pending))
            self.bytes += self.pending
            self.pending = 0
            self.event.set()

    def isatty(self):
        return False


IMAGE = None


def build(cols, rows, mode, strategy="smart"):
    from prompt_toolkit.data_structures import Size
    from prompt_toolkit.output.vt100 import Vt100_Output

    from chungus_bullet.hil.annotators import PairRequest
    from chungus_bullet.hil.selection import valid_mask
    from chungus_bullet.hil.tui import COLOR_DEPTHS
    rgb, sky = noisy_scene()
    if IMAGE:
        import cv2
        rgb = cv2.cvtColor(cv2.resize(cv2.imread(IMAGE), (424, 240)), cv2.COLOR_BGR2RGB)
        sky = np.zeros((240, 424), bool)
    pred = np.tile(np.linspace(0, 1, 424, dtype=np.float32), (240, 1))
    v = valid_mask(rgb.shape[:2], sky)
    reqs = [PairRequest("a", rgb, 80, 170, "a", rgb, 330, 200, 0, i, 1000, strategy, pred_a=pred, pred_b=pred,
                        valid_a=v, valid_b=v, frame_id="a") for i in range(1000)]
    sink = Sink()
    out = Vt100_Output(sink, lambda: Size(rows=rows, columns=cols), term="xterm-256color",
                       default_color_depth=COLOR_DEPTHS[mode])
    return reqs, sink, out


def bench_redraw(cols, rows, mode, runs):
    from prompt_toolkit.application.current import set_app
    from prompt_toolkit.input import create_pipe_input

    from chungus_bullet.hil.tui import build_label_app
    reqs, sink, out = build(cols, rows, mode)
    with create_pipe_input() as inp:
        app = build_label_app(reqs, input=inp, output=out, mode=mode, refresh_interval=None)
        ctx = set_app(app)
        ctx.__enter__()
        ui = app.label_ui
        full, change, nbytes, full_cpu, change_cpu = [], [], [], [], []
        for k in range(runs):
            ui.changed()
            app.renderer.reset()
            t, c = time.perf_counter(), time.process_time()
            app.renderer.render(app, app.layout)
            full.append(time.perf_counter() - t)
            full_cpu.append(time.process_time() - c)
            nbytes.append(sink.flushes[-1][1] if sink.flushes else 0)
            ui.set_label((-1, 0, 1)[k % 3])
            t, c = time.perf_counter(), time.process_time()
            app.renderer.render(app, app.layout)
            change.append(time.perf_counter() - t)
            change_cpu.append(time.process_time() - c)
        ctx.__exit__(None, None, None)
    med = statistics.median
    return med(full), med(change), med(nbytes), med(full_cpu), med(change_cpu)


def bench_latency(cols, rows, mode, runs, keys, strategy="smart"):
    from prompt_toolkit.input import create_pipe_input

    from chungus_bullet.hil.tui import build_label_app
    reqs, sink, out = build(cols, rows, mode, strategy)
    lat = []
    with create_pipe_input() as inp:
        app = build_label_app(reqs, input=inp, output=out, mode=mode, refresh_interval=None)
        th = threading.Thread(target=app.run, daemon=True)
        th.start()
        deadline = time.monotonic() + 10
        while not sink.flushes and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.3)
        for k in range(runs):
            key = keys[k % len(keys)]
            sink.event.clear()
            n0 = len(sink.flushes)
            t = time.perf_counter()
            inp.send_text(key)
            if not sink.event.wait(2.0):
                continue
            while len(sink.flushes) <= n0:
                time.sleep(0.0005)
            lat.append(sink.flushes[n0][0] - t)
            time.sleep(0.05)
        inp.send_text("q")
        th.join(5)
    return statistics.median(lat) if lat else float("nan"), len(lat)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cols", type=int, default=200)
    ap.add_argument("--rows", type=int, default=60)
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--mode", nargs="+", default=["truecolor", "256", "ascii"])
    ap.add_argument("--image", default=None, help="a 424x240 PNG (e.g. a session image) instead of the noisy scene")
    args = ap.parse_args(argv)
    global IMAGE
    IMAGE = args.image
    print(f"terminal {args.cols}x{args.rows}, image {args.image or 'noisy synthetic scene'}, medians of "
          f"{args.runs} runs; wall ms (cpu ms of this process)")
    print(f"{'mode':>9} {'full redraw ms':>18} {'label change ms':>18} {'bytes/full':>10} "
          f"{'key->screen ms (label)':>22} {'key->screen ms (manual move)':>28}")
    for mode in args.mode:
        full, change, nbytes, fc, cc = bench_redraw(args.cols, args.rows, mode, args.runs)
        lat, n = bench_latency(args.cols, args.rows, mode, args.runs, ["3", "1", "2"])
        latm, nm = bench_latency(args.cols, args.rows, mode, args.runs, ["l", "h", "j", "k"], strategy="manual")
        print(f"{mode:>9} {f'{1000 * full:.1f} ({1000 * fc:.1f})':>18} {f'{1000 * change:.1f} ({1000 * cc:.1f})':>18} "
              f"{nbytes:>10.0f} {1000 * lat:>22.1f} "
              f"{1000 * latm:>28.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
