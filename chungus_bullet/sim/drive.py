"""`chungus-bullet drive`: drive the Jackal in a world with keys, a script or pure pursuit.

    chungus-bullet drive worlds/lot.json                     # keys when run in a terminal
    chungus-bullet drive worlds/lot.json --keys              # arrows / wasd, space stop, q quit
    chungus-bullet drive worlds/lot.json --script follow     # pure pursuit along the planner's route
    chungus-bullet drive worlds/lot.json --script path.json  # [[v, w, duration], ...] (m/s, rad/s, s)

Writes under -o OUT: `frames/frame_NNNNN.png` (camera RGB every --frame-every control ticks)
and `trajectory.json` (one record per control tick: t, pose, odom, cmd, vel, crashed, stuck,
terrain; plus the outcome). The drive stops at --seconds, on a crash, when the robot is stuck
(scripted modes), when every waypoint is reached (follow) or at the end of the script.
Without --keys or --script, a terminal gets keys and anything else gets `follow`.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserError

KEY_SPEED_STEP = 0.25     # [m/s] per key press
KEY_YAW_STEP = 0.5        # [rad/s] per key press


# ----------------------------------------------------------------------------- controllers

@dataclass(frozen=True)
class PursuitConfig:
    lookahead: float = 1.2      # [m]
    speed: float = 0.8          # [m/s] cruise speed (clipped by the simulator's limit)
    max_yaw_rate: float = 1.5   # [rad/s]
    slow_angle: float = 0.8     # [rad] heading error at which the speed has dropped to ~0


class PurePursuit:
    """Follow the polyline start -> waypoints; a waypoint counts once within its tolerance."""

    def __init__(self, route: np.ndarray, tolerance: float, config: PursuitConfig = PursuitConfig()):
        self.route = np.asarray(route, float)
        self.tolerance = float(tolerance)
        self.config = config
        self.next_wp = 1            # index into route of the waypoint we are heading to

    @property
    def done(self) -> bool:
        return self.next_wp >= len(self.route)

    def __call__(self, pose) -> tuple[float, float]:
        x, y, yaw = pose
        c = self.config
        while not self.done and math.hypot(*(self.route[self.next_wp] - (x, y))) <= self.tolerance:
            self.next_wp += 1
        if self.done:
            return 0.0, 0.0
        a, b = self.route[self.next_wp - 1], self.route[self.next_wp]
        ab = b - a
        seg = float(np.dot(ab, ab))
        s = 0.0 if seg == 0 else float(np.clip(np.dot((x, y) - a, ab) / seg, 0, 1))
        # lookahead point along the segment (or the waypoint itself when close)
        proj = a + s * ab
        remaining = math.sqrt(seg) * (1 - s)
        target = b if remaining <= c.lookahead else proj + ab / math.sqrt(seg) * c.lookahead
        dx, dy = target[0] - x, target[1] - y
        alpha = math.atan2(dy, dx) - yaw
        alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
        dist = max(math.hypot(dx, dy), 1e-6)
        # slow down with the heading error, turn on the spot beyond slow_angle
        v = c.speed * max(0.0, 1.0 - abs(alpha) / c.slow_angle)
        w = 2.0 * max(v, 0.4) * math.sin(alpha) / min(dist, c.lookahead)
        return v, float(np.clip(w, -c.max_yaw_rate, c.max_yaw_rate))


def load_script(path: str | os.PathLike) -> list[tuple[float, float, float]]:
    """[[v, w, duration], ...] from a JSON file; UserError with one line if malformed."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"{path}: no such script file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read ({exc.__class__.__name__})") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(data, list) or not data:
        raise UserError(f"{path}: expected a non-empty list of [v, w, duration]")
    out = []
    for i, row in enumerate(data):
        if (not isinstance(row, list) or len(row) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                           for v in row) or row[2] <= 0):
            raise UserError(f"{path}: entry {i} must be [v, w, duration] with duration > 0, got {json.dumps(row)[:40]}")
        out.append((float(row[0]), float(row[1]), float(row[2])))
    return out


class ScriptedTwist:
    """Twist from a [v, w, duration] list as a function of sim time; None after its end."""

    def __init__(self, rows):
        self.ends = np.cumsum([r[2] for r in rows])
        self.rows = rows

    def __call__(self, t: float):
        k = int(np.searchsorted(self.ends, t + 1e-9, side="right"))
        return None if k >= len(self.rows) else self.rows[k][:2]


# ----------------------------------------------------------------------------- recording

class Recorder:
    """Trajectory records every tick and camera frames every `frame_every` ticks."""

    def __init__(self, sim, out: Path, frame_every: int = 5):
        import cv2  # noqa: F401 (fail early)

        self.sim = sim
        self.out = Path(out)
        self.frames_dir = self.out / "frames"
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        self.frame_every = frame_every
        self.records: list[dict] = []
        self.frames: list[str] = []
        self.ticks = 0

    def record(self, state) -> None:
        import cv2

        rec = {"t": round(state.t, 6), "pose": _r(state.pose), "odom": _r(state.odom),
               "cmd": _r(state.cmd), "vel": _r(state.vel), "crashed": state.crashed,
               "crash_with": state.crash_with, "stuck": state.stuck, "terrain": state.terrain}
        if self.frame_every > 0 and self.ticks % self.frame_every == 0:
            frame = self.sim.camera()
            name = f"frame_{len(self.frames):05d}.png"
            cv2.imwrite(str(self.frames_dir / name), frame.rgb[..., ::-1])
            self.frames.append(name)
            rec["frame"] = f"frames/{name}"
        self.records.append(rec)
        self.ticks += 1

    def save(self, summary: dict) -> Path:
        path = self.out / "trajectory.json"
        path.write_text(json.dumps({**summary, "frames": len(self.frames), "records": self.records}, indent=1) + "\n")
        return path


def _r(a) -> list[float]:
    return [round(float(v), 6) for v in a]


# ----------------------------------------------------------------------------- modes

def drive_scripted(sim, policy: Callable, recorder: Recorder, seconds: float, dt: float,
                   stop_when_stuck: bool = True, done: Callable[[], bool] | None = None) -> str:
    """Run `policy(state) -> (v, w) | None` until it returns None ("script_end"), `done()`
    ("reached"), a crash, being stuck, or `seconds` ("timeout"); returns why."""
    state = sim.state()
    recorder.record(state)
    n = int(round(seconds / dt))
    for _ in range(n):
        cmd = policy(state)
        if done is not None and done():
            return "reached"
        if cmd is None:
            return "script_end"
        state = sim.step(cmd[0], cmd[1], dt)
        recorder.record(state)
        if state.crashed:
            return "crashed"
        if stop_when_stuck and state.stuck:
            return "stuck"
    return "timeout"


def _drive_bindings(cmd: dict, status: dict, limits):
    """The driving keys: each nudges the commanded twist `cmd` (clipped to the robot's limits)."""
    from prompt_toolkit.key_binding import KeyBindings

    kb = KeyBindings()

    def nudge(dv: float, dw: float) -> None:
        cmd["v"] = float(np.clip(cmd["v"] + dv, -limits.max_speed, limits.max_speed))
        cmd["w"] = float(np.clip(cmd["w"] + dw, -limits.max_yaw_rate, limits.max_yaw_rate))

    @kb.add("up")
    @kb.add("w")
    def _faster(event):
        "Faster forward."
        nudge(KEY_SPEED_STEP, 0)

    @kb.add("down")
    @kb.add("s")
    def _slower(event):
        "Slower / backwards."
        nudge(-KEY_SPEED_STEP, 0)

    @kb.add("left")
    @kb.add("a")
    def _left(event):
        "Turn left (counter-clockwise)."
        nudge(0, KEY_YAW_STEP)

    @kb.add("right")
    @kb.add("d")
    def _right(event):
        "Turn right (clockwise)."
        nudge(0, -KEY_YAW_STEP)

    @kb.add(" ")
    def _stop(event):
        "Stop."
        cmd["v"] = cmd["w"] = 0.0

    @kb.add("q")
    @kb.add("c-c")
    def _quit(event):
        "Quit."
        status["reason"] = "quit"
        event.app.exit()

    return kb


def _drive_text(name: str, st, cmd: dict, seconds: float, frames: int) -> str:
    return (f" chungus-bullet drive  {name}   t = {st.t:6.1f} s / {seconds:g} s\n"
            f" cmd  v = {cmd['v']:+.2f} m/s  w = {cmd['w']:+.2f} rad/s\n"
            f" vel  v = {st.vel[0]:+.2f} m/s  w = {st.vel[1]:+.2f} rad/s\n"
            f" pose x = {st.pose[0]:+7.2f}  y = {st.pose[1]:+7.2f}  yaw = {math.degrees(st.pose[2]):+6.1f} deg\n"
            f" terrain {st.terrain:12s} {'CRASHED into ' + str(st.crash_with) if st.crashed else ''}"
            f"{' STUCK' if st.stuck else ''}\n"
            f" frames saved: {frames}\n\n"
            " arrows / wasd: speed and turn   space: stop   q: quit")


def drive_keys(sim, recorder: Recorder, seconds: float, dt: float, input=None, output=None) -> str:
    """Full-screen terminal driving: arrows/wasd change the twist, space stops, q quits.
    The simulation runs in real time (or slower) while the app is up; `input`/`output` are
    injectable (tests use a pipe input and a dummy output)."""
    import asyncio

    from prompt_toolkit.application import Application
    from prompt_toolkit.layout import HSplit, Layout, Window
    from prompt_toolkit.layout.controls import FormattedTextControl

    cmd = {"v": 0.0, "w": 0.0}
    status = {"state": sim.state(), "reason": "timeout"}
    recorder.record(status["state"])
    text = FormattedTextControl(lambda: _drive_text(sim.spec.name, status["state"], cmd, seconds, len(recorder.frames)))
    app = Application(layout=Layout(HSplit([Window(text)])), key_bindings=_drive_bindings(cmd, status, sim.config),
                      full_screen=True, input=input, output=output)

    async def loop():
        n = int(round(seconds / dt))
        for _ in range(n):
            t0 = time.monotonic()
            st = sim.step(cmd["v"], cmd["w"], dt)
            status["state"] = st
            recorder.record(st)
            app.invalidate()
            if st.crashed:
                status["reason"] = "crashed"
                break
            await asyncio.sleep(max(0.0, dt - (time.monotonic() - t0)))
        if app.is_running and status["reason"] != "quit":
            app.exit()

    app.run(pre_run=lambda: app.create_background_task(loop()))
    return status["reason"]


# ----------------------------------------------------------------------------- command

def run_drive(world: str, task: str | None = None, script: str | None = None, keys: bool = False,
              seconds: float = 60.0, out: str | None = None, renderer: str = "auto", seed: int = 0,
              frame_every: int = 5, dt: float = 0.1, input=None, output=None) -> dict:
    """The `drive` subcommand as a function; returns the trajectory summary."""
    from .worldspec import load_world

    if script is not None and keys:
        raise UserError("choose one of --keys and --script")
    if not seconds > 0:
        raise UserError(f"--seconds must be positive, got {seconds}")
    if frame_every < 0:
        raise UserError("--frame-every must be >= 0")
    spec = load_world(world)
    the_task = spec.task(task)
    rows = load_script(script) if script not in (None, "follow") else None
    if script is None and not keys:
        keys = sys.stdin.isatty() and sys.stdout.isatty() and input is None
        script = None if keys else "follow"
    out_dir = Path(out) if out else Path("out") / f"drive_{spec.name}"
    from .simulator import SimConfig, Simulator  # pybullet prints a banner: after the checks

    t_wall = time.monotonic()
    with Simulator(spec, SimConfig(renderer=renderer), seed=seed) as sim:
        sim.reset(the_task.start)
        rec = Recorder(sim, out_dir, frame_every)
        if keys:
            mode = "keys"
            reason = drive_keys(sim, rec, seconds, dt, input=input, output=output)
            policy = None
        elif rows is not None:
            mode = "script"
            scripted = ScriptedTwist(rows)
            policy = lambda st: scripted(st.t)  # noqa: E731
            reason = drive_scripted(sim, policy, rec, seconds, dt)
        else:
            mode = "follow"
            from .planner import planned_route

            policy = PurePursuit(planned_route(spec, the_task.name), 0.6,      # around what blocks the line
                                 PursuitConfig(speed=min(0.8, sim.config.max_speed)))
            reason = drive_scripted(sim, lambda st: policy(st.pose), rec, seconds, dt,
                                    done=lambda: policy.done)
        final = sim.state()
        summary = {"world": spec.name, "task": the_task.name, "seed": seed, "mode": mode,
                   "renderer": sim.renderer.active, "dt": dt, "result": reason,
                   "waypoints_reached": _waypoints_reached(the_task, [r["pose"] for r in rec.records]),
                   "final_pose": _r(final.pose), "crashed": final.crashed, "crash_with": final.crash_with,
                   "sim_time": round(final.t, 6), "wall_time": round(time.monotonic() - t_wall, 3)}
        path = rec.save(summary)
    summary["trajectory"] = str(path)
    return summary


def _waypoints_reached(task, poses) -> int:
    """How many of the task's waypoints the poses reached, in order (within its reach tolerance)."""
    k = 0
    for p in poses:
        if k < len(task.waypoints) and math.hypot(p[0] - task.waypoints[k][0], p[1] - task.waypoints[k][1]) \
                <= task.reach_tolerance:
            k += 1
    return k


def _cmd_drive(args) -> int:
    summary = run_drive(args.world, task=args.task, script=args.script, keys=args.keys,
                        seconds=args.seconds, out=args.out, renderer=args.renderer, seed=args.seed,
                        frame_every=args.frame_every, dt=args.dt)
    print(f"drive {summary['world']}/{summary['task']} ({summary['mode']}, {summary['renderer']}): "
          f"{summary['result']} after {summary['sim_time']:.1f} s sim / {summary['wall_time']:.1f} s wall, "
          f"final pose {summary['final_pose']}; wrote {summary['trajectory']}")
    return 1 if summary["result"] in ("crashed", "stuck") else 0


def register(subparsers) -> None:
    ap = subparsers.add_parser("drive", help="drive the Jackal with keys, a script or pure pursuit; save frames",
                               description=__doc__.split("\n\n")[0])
    ap.add_argument("world", help="world spec .json (e.g. worlds/lot.json)")
    ap.add_argument("--task", default=None, help="task name (default: the world's first task)")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--script", metavar="PATH|follow", default=None,
                      help="JSON list of [v, w, duration], or 'follow' for pure pursuit along the waypoints")
    mode.add_argument("--keys", action="store_true", help="drive with the keyboard in the terminal")
    ap.add_argument("--seconds", type=float, default=120.0, help="sim time limit [s] (default 120)")
    ap.add_argument("-o", "--out", default=None, help="output folder (default out/drive_<world>)")
    ap.add_argument("--renderer", choices=("auto", "egl", "tiny"), default="auto")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frame-every", type=int, default=5, help="save a camera frame every N ticks (0: none)")
    ap.add_argument("--dt", type=float, default=0.1, help="control period [s] (multiple of 1/240)")
    ap.set_defaults(func=_cmd_drive)
