"""Simulator benchmark: a table per world (every worlds/*.json, else the generator's kinds).

    .venv/bin/python benchmarks/bench_sim.py [WORLD.json ...] [--frames 7] [--renderers egl,tiny]

Per world and renderer, "median wall (min wall) cpu median CPU" of --frames runs after one
warm-up, in ms:
  render   pybullet getCameraImage alone (RGB + depth + segmentation, 424x240)
  frame    Simulator.camera(): render + depth/segmentation decoding + ground truth per pixel
           + lighting/noise pass
The machine is shared, so the header prints the load average; the min is the least disturbed
run and the CPU time is what the frame costs whatever the load.
Per world: physics steps/s (240 Hz, driving), LiDAR scan ms (1081 rays), generation s (the
generator for the world's kind and seed, when sim/generate.py is there), cold load s (Simulator
construction with an empty asset cache: meshes and textures built), load s (Simulator
construction with the cache warm: pybullet client, renderer, world bodies, robot). Python
imports (~2-3 s, mostly trimesh/scipy) are not included.
"""
from __future__ import annotations

import argparse
import glob
import logging
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from chungus_bullet.sim.sensors import Camera  # noqa: E402
from chungus_bullet.sim.simulator import SimConfig, Simulator  # noqa: E402
from chungus_bullet.sim.worldspec import load_world  # noqa: E402


def _median_ms(fn, n: int) -> tuple[float, float, float]:
    """(median wall, min wall, median CPU) time of fn() over n runs after one warm-up [ms].
    CPU = this process's CPU time (all its threads, llvmpipe's included): unlike wall time it
    barely moves when other processes compete for the cores, and it bounds the wall time of an
    undisturbed run from above when the work is single-threaded."""
    fn()
    ts, cs = [], []
    for _ in range(n):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    return 1000.0 * statistics.median(ts), 1000.0 * min(ts), 1000.0 * statistics.median(cs)


def _generation_s(spec) -> float | None:
    from chungus_bullet.sim.generate import generate_world

    kind = spec.kind
    if kind == "custom":
        return None
    t0 = time.perf_counter()
    generate_world(kind, spec.seed)
    return time.perf_counter() - t0


def _cold_load_s(spec) -> float:
    """Simulator construction with an empty asset cache (meshes and textures built from scratch)."""
    import tempfile

    old = os.environ.get("CHUNGUS_CACHE")
    with tempfile.TemporaryDirectory(prefix="bench_sim_cache_") as tmp:
        os.environ["CHUNGUS_CACHE"] = tmp
        try:
            t0 = time.perf_counter()
            Simulator(spec, SimConfig(renderer="tiny"), seed=0).close()
            return time.perf_counter() - t0
        finally:
            if old is None:
                os.environ.pop("CHUNGUS_CACHE", None)
            else:
                os.environ["CHUNGUS_CACHE"] = old


def bench_world(spec, renderers, frames: int) -> dict:
    row = {"world": spec.name, "objects": len(spec.objects), "render": {}, "frame": {}}
    row["gen_s"] = _generation_s(spec)
    row["cold_s"] = _cold_load_s(spec)
    for r in renderers:
        t0 = time.perf_counter()
        sim = Simulator(spec, SimConfig(renderer=r), seed=0)
        load = time.perf_counter() - t0
        try:
            row.setdefault("load_s", {})[sim.renderer.active] = load
            sim.reset()
            for _ in range(5):
                sim.step(0.5, 0.0)
            cam = sim.camera_model
            T = Camera.T_world_cam_from_link(sim.robot.link_pose("camera_link"))
            view = cam.view_matrix(T)
            light = sim.lighting.pybullet_light()
            H, W = cam.shape
            row["render"][sim.renderer.active] = _median_ms(
                lambda: sim.renderer.render(W, H, view, cam.projection_matrix, light), frames)
            row["frame"][sim.renderer.active] = _median_ms(sim.camera, frames)
            if r == renderers[0]:
                row["lidar_ms"] = _median_ms(sim.lidar, frames)[0]
                sim.reset()
                n_ctrl = 20
                t0 = time.perf_counter()
                for k in range(n_ctrl):
                    sim.step(0.6, 0.4 if k % 10 < 5 else -0.4, 0.1)
                el = time.perf_counter() - t0
                row["steps_per_s"] = n_ctrl * sim.substeps(0.1) / el
        finally:
            sim.close()
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("worlds", nargs="*", help="world files (default: worlds/*.json)")
    ap.add_argument("--frames", type=int, default=7, help="timed runs per figure (median)")
    ap.add_argument("--renderers", default="egl,tiny")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    renderers = [r.strip() for r in args.renderers.split(",") if r.strip()]
    paths = args.worlds or sorted(glob.glob(str(ROOT / "worlds" / "*.json")))
    if paths:
        specs = [load_world(pth) for pth in paths]
    else:
        from chungus_bullet.sim.generate import generate_world
        specs = [generate_world(k, 0) for k in ("forest", "warehouse", "lot", "dark_lot")]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"# bench_sim: {os.cpu_count()} CPUs visible, load average {load:.1f} at start, frames={args.frames}, "
          f"image 424x240, physics 240 Hz; render/frame cells: median wall (min wall) median CPU, ms")
    head = ["world", "objects"] + [f"render {r}" for r in renderers] + [f"frame {r}" for r in renderers] + \
        ["phys steps/s", "lidar ms", "gen s", "cold load s"] + [f"load {r} s" for r in renderers]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for spec in specs:
        row = bench_world(spec, renderers, args.frames)

        def f(v, fmt):
            if v is None:
                return "-"
            if isinstance(v, tuple):
                return f"{format(v[0], fmt)} ({format(v[1], fmt)}) cpu {format(v[2], fmt)}"
            return format(v, fmt)
        cells = [row["world"], str(row["objects"])]
        cells += [f(row["render"].get(r), ".1f") for r in renderers]
        cells += [f(row["frame"].get(r), ".1f") for r in renderers]
        cells += [f(row.get("steps_per_s"), ".0f"), f(row.get("lidar_ms"), ".1f"), f(row.get("gen_s"), ".2f"),
                  f(row.get("cold_s"), ".2f")]
        cells += [f(row.get("load_s", {}).get(r), ".2f") for r in renderers]
        print("| " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
