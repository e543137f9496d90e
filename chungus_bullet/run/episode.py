"""One episode: config -> world + task + method + annotator -> EpisodeResult (and a folder).

    result = run_episode(RunConfig(method="chungus", seed=0).updated({"output.dir": "runs/x"}))

One control tick (10 Hz; docs/ARCHITECTURE.md, "One tick"):
    camera every `sim.perception_every` ticks, LiDAR every `sim.lidar_every` -> the method's BEV map;
    if the HiL learner wants to ask about the frame: brake to a stop, ask, retrain, fuse;
    waypoint sequencing -> MPPI (the same controller for every method) -> a re-route trigger may
    request an ask -> Simulator.step(v, w)

The labelling and retraining pauses are charged to the episode clock but not to the driving time
and not to the real-time factor. Success = every waypoint reached in order. Failure: a crash
(RobotState.crashed), stuck (the robot stayed within `limits.stuck_radius` for `limits.stuck_time`
s of driving, or the simulator's own stuck flag held for a quarter of that), or timeout.
"""
from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..hil.annotators import AnnotatorError
from ..hil.asks import AskRequest, Reason
from ..nav.methods import BlindMethod, FixedPredictor, LidarMethod, Timings, VisionMethod
from ..nav.mppi import MPPI, WaypointFollower
from ..nav.reroute import RerouteDetector, flat_ground
from ..perception import workers as perception_workers
from ..provenance import code_version, environment
from ..seeding import SeedTree
from .config import RunConfig, outcome_record
from .observers import NoveltyRecord, TickView, TrajectoryPicture, Video
from .predictors import HilPredictor, ModelPredictor
from .result import EpisodeResult
from .snapshot import DriveSnapshot, drive_externals, recorded_config

STAGES = ("render", "perception", "mapping", "control", "physics")
REROUTE_LOOK_S = 5.0        # [s] a re-route ask waits this long for a frame that shows its cell


class Status:
    """One live status line on a terminal (carriage return), a plain line every 10 s otherwise."""

    def __init__(self, enabled: bool, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last_wall = 0.0
        self._last_sim = -1e9
        self._width = 0

    def update(self, text: str, sim_t: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty:
            if now - self._last_wall < 0.25:
                return
            self._last_wall = now
            self.stream.write("\r" + text + " " * max(0, self._width - len(text)))
            self.stream.flush()
            self._width = len(text)
        elif sim_t - self._last_sim >= 10.0:
            self._last_sim = sim_t
            self.stream.write(text + "\n")
            self.stream.flush()

    def message(self, text: str) -> None:
        if not self.enabled:
            return
        if self.tty and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self._width = 0
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()


def resolve_annotator(name: str) -> str:
    """`auto`: terminal when stdin and stdout are terminals, else the scripted oracle."""
    if name != "auto":
        return name
    return "terminal" if sys.stdin.isatty() and sys.stdout.isatty() else "oracle"


def make_method(cfg: RunConfig, spec, out_dir: Path | None, log, resume: str | None = None, annotator=None,
                restore: bool = True):
    """(method, notes, HiL learner or None) for `cfg.method` in the world `spec`; `restore`: a
    resumed session's learner is rebuilt from its labels (False: a drive snapshot replaces it)."""
    seeds = SeedTree(cfg.seed)
    mcfg = replace(cfg.map, bounds=tuple(spec.bounds))
    pc = cfg.perception
    if cfg.method == "blind":
        return BlindMethod(mcfg), [], None
    if cfg.method == "lidar":
        return LidarMethod(mcfg, cfg.sim.lidar_every), [], None
    every = cfg.sim.perception_every
    if cfg.method == "gt-vision":
        m = VisionMethod("gt-vision", FixedPredictor(lambda frame: frame.traversability), mcfg, every, pc.min_snr)
        return m, ["gt-vision: ground-truth pixels instead of a prediction (diagnostic upper bound)"], None
    if cfg.method == "big-chungus":
        from ..perception.checkpoints import load_big_chungus

        model, note = load_big_chungus(pc.checkpoint, log, pc.backbone, pc.backbone_options(), pc.last_stage)
        model.evaluate = pc.evaluate
        return VisionMethod("big-chungus", ModelPredictor(model, pc.familiarity_gate), mcfg, every, pc.min_snr), [note], None
    if cfg.method in ("wvn", "wvn-5min"):
        from ..perception.backbone import get_backbone
        from ..wvn.online import WvnPredictor

        pred = WvnPredictor(cfg.wvn, get_backbone(pc.backbone, **pc.backbone_options()), seeds.int_seed("wvn"))
        return VisionMethod(cfg.method, pred, mcfg, every, pc.min_snr), [], None
    # chungus: HiL from no labels
    from ..hil.annotators import make_annotator
    from ..hil.loop import HilLearner
    from ..hil.session import SessionStore
    from ..perception.checkpoints import hil_model

    hc = replace(cfg.hil, min_snr=pc.min_snr, seed=seeds.int_seed("hil"))
    model = hil_model(seeds.int_seed("perception/head"), pc.backbone, pc.backbone_options(), pc.last_stage)
    model.evaluate = pc.evaluate
    who = resolve_annotator(hc.annotator)
    if annotator is None:
        annotator = make_annotator(who, label_noise=hc.label_noise, seed=seeds.int_seed("annotator"),
                                   replay_file=hc.replay_file, mode="ascii" if cfg.output.ascii else "auto",
                                   show_image=cfg.output.show_image)
    store = None
    if resume:
        store = SessionStore.open(resume, kind="run")
    elif out_dir is not None:
        store = SessionStore.create(out_dir / "session", {
            "source": "run", "world": spec.name, "task": spec.task(cfg.task).name, "method": cfg.method, "seed": cfg.seed, "alpha": hc.alpha,
            "selection": hc.selection, "annotator": who, "backbone": model.backbone.name,
            "run_config": recorded_config(cfg.updated({"hil.annotator": who}))})
    learner = HilLearner(model, annotator, hc, store=store, log=None)   # the runner logs each pause
    notes = []
    if resume and restore:
        n = learner.restore()
        notes.append(f"resumed session {resume} with {n} labelled images")
        log(f"resumed {resume}: {n} labelled images, {len(learner.labels)} labels")
    predictor = HilPredictor(learner, hc.max_images, pc.familiarity_gate)
    return VisionMethod("chungus", predictor, mcfg, every, pc.min_snr), notes, learner


def shortest_feasible_length(spec, task) -> float | None:
    """Length [m] of the shortest route through the task's waypoints on the ground truth (the
    planner's grid: solid objects inflated by its robot radius, impassable ground blocked; cost-blind,
    so the length, not the preferred ground, counts); None if there is none."""
    from ..sim import planner

    path = planner.plan_route(planner.plan_grid(spec), task.route(), cost_weight=0.0)
    return None if path is None else planner.path_length(path)


def _log_reason(event, predictor) -> str:
    if event.reason == Reason.NOVEL.value:
        thr = getattr(getattr(predictor, "last_result", None), "threshold", float("nan"))
        return f"novel, threshold was {thr:.3g}"
    return Reason(event.reason).words


def run_episode(config: RunConfig = RunConfig(), world=None, *, resume: str | None = None, annotator=None,
                sim_factory=None, observers=()) -> EpisodeResult:
    """Run one episode. `world`: a WorldSpec instead of `config.world`; `resume`: a session folder
    to continue; `annotator`: an Annotator object instead of `config.hil.annotator`; `observers`:
    more run/observers.Observer objects. Writes `config.output.dir` when it is set."""
    from ..sim.presets import resolve_world
    from ..sim.simulator import SimConfig, Simulator

    cfg = config
    spec = world if world is not None else resolve_world(cfg.world)
    tsk = spec.task(cfg.task)
    out_dir = Path(cfg.output.dir) if cfg.output.dir is not None else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    status = Status(cfg.output.status)
    log = status.message
    seeds = SeedTree(cfg.seed)
    threads_before = None
    if cfg.perception.torch_threads is not None:
        import torch

        threads_before = torch.get_num_threads()
        torch.set_num_threads(int(cfg.perception.torch_threads))
    sc = cfg.sim
    if sim_factory is None:
        sim = Simulator(spec, SimConfig(renderer=sc.renderer, max_speed=sc.max_speed,
                                        max_yaw_rate=max(sc.max_yaw_rate, 0.1)), seed=seeds.int_seed("sim"))
    else:
        sim = sim_factory(spec, cfg)
    restore_workers = perception_workers.use(cfg.perception.workers)    # the prediction's threads, this episode
    try:
        state = sim.reset(tsk.start)
        mcfg = replace(cfg.mppi, v_max=sc.max_speed, w_max=sc.max_yaw_rate, dt=sc.control_dt,
                       seed=seeds.int_seed("mppi"))
        ctrl = MPPI(mcfg)
        follower = WaypointFollower(np.array(tsk.waypoints), tsk.reach_tolerance)
        timings = Timings()
        traj: list[list[float]] = []
        label_events: list[dict] = []
        pause_wall = labelling = retrain = 0.0
        crash_info: dict = {}

        def physics(v, w):
            t0 = time.perf_counter()
            st = sim.step(v, w, sc.control_dt)
            timings.add("physics", time.perf_counter() - t0)
            p = st.pose
            traj.append([round(float(st.t), 3), float(p[0]), float(p[1]), float(p[2]), float(v), float(w),
                         float(st.vel[0]), float(st.vel[1])])
            if st.crashed and not crash_info:
                crash_info["with"] = st.crash_with
            return st

        def brake(st):
            """Zero twist until the robot stands still (before the learner asks)."""
            for _ in range(10):
                if abs(float(st.vel[0])) < 0.05 and abs(float(st.vel[1])) < 0.1:
                    break
                st = physics(0.0, 0.0)
            return st

        drive = DriveSnapshot(resume) if resume else None
        resumed = drive is not None and drive.exists()       # False: an older session, the drive starts again
        method, notes, learner = make_method(cfg, spec, out_dir, log, resume=resume, annotator=annotator,
                                             restore=not resumed)
        if drive is None and learner is not None and learner.store is not None:
            drive = DriveSnapshot(learner.store.root)
        if cfg.method == "wvn-5min":
            state = _wvn_demo(cfg, spec, tsk, sim, method.predictor, log)
        predictor = method.predictor if learner is not None else None
        # a resumed session counts on from what it had (status line, image numbers)
        n_images, n_labels = (len(learner.known), len(learner.labels)) if learner is not None else (0, 0)

        route_len = tsk.length()
        shortest = shortest_feasible_length(spec, tsk)
        timeout = (cfg.limits.timeout_s if cfg.limits.timeout_s is not None
                   else 60.0 + 3.0 * (shortest if shortest is not None else route_len) / sc.max_speed)
        t_start = float(state.t)
        stuck_since = None
        outcome, reason = None, None
        traj.append([round(float(state.t), 3), *(float(v) for v in state.pose[:3]), 0.0, 0.0,
                     float(state.vel[0]), float(state.vel[1])])
        tick = 0
        wall0 = time.perf_counter()          # the real-time factor counts from the first tick
        follower.update(state.pose[:2], state.t)
        triggers = cfg.hil.triggers
        reroute = (RerouteDetector(radius=cfg.map.robot_radius, lethal=mcfg.lethal_threshold,
                                   risky=mcfg.trav_threshold) if learner is not None and triggers.reroute else None)
        last_reroute = -math.inf
        phase = pending = None

        def save(phase: str, pending=None) -> None:
            """The drive snapshot (run/snapshot.py): before an ask and after its label event."""
            nonlocal pause_wall
            if drive is None or not cfg.output.snapshots:
                return
            t0 = time.perf_counter()
            drive.save(phase, {
                "tick": tick, "state": state, "traj": traj, "label_events": label_events, "timings": timings,
                "pause_wall": pause_wall, "labelling": labelling, "retrain": retrain, "crash_info": crash_info,
                "n_images": n_images, "n_labels": n_labels, "stuck_since": stuck_since,
                "last_reroute": last_reroute, "t_start": t_start, "notes": notes, "method": method,
                "ctrl": ctrl, "follower": follower, "reroute": reroute, "pending": pending,
                "wall": time.perf_counter() - wall0, "sim": sim.snapshot()}, drive_externals(sim, learner), learner)
            pause_wall += time.perf_counter() - t0          # a pause of the drive, as the ask is

        if resumed:                                  # drive on from the last ask or label event
            phase, L = drive.load(drive_externals(sim, learner), learner.model)
            method, ctrl, follower, reroute, pending = L["method"], L["ctrl"], L["follower"], L["reroute"], L["pending"]
            traj, label_events, timings, crash_info = L["traj"], L["label_events"], L["timings"], L["crash_info"]
            pause_wall, labelling, retrain = L["pause_wall"], L["labelling"], L["retrain"]
            n_images, n_labels, stuck_since, last_reroute = L["n_images"], L["n_labels"], L["stuck_since"], L["last_reroute"]
            tick, t_start = L["tick"], L["t_start"]
            predictor = method.predictor
            learner = predictor.learner
            state = sim.restore(L["sim"])
            wall0 = time.perf_counter() - L["wall"]
            notes = [*L["notes"], f"resumed at t={float(state.t) - t_start:.1f} s (tick {tick}) from {resume}"]
            log(f"resumed {resume}: the drive goes on at t={float(state.t) - t_start:.1f} s, "
                f"({float(state.pose[0]):.2f}, {float(state.pose[1]):.2f}), {len(learner.known)} labelled "
                f"images, {len(learner.labels)} labels" + ("; the interrupted ask first" if phase == "ask" else ""))
        obs = list(observers)
        if out_dir is not None:
            obs.append(TrajectoryPicture(out_dir / "trajectory.png"))
            if cfg.output.video:
                obs.append(Video(out_dir / "episode.mp4", 1.0 / (sc.control_dt * sc.perception_every),
                                 sc.perception_every))
            if cfg.output.record_novelty and learner is not None:
                obs.append(NoveltyRecord(out_dir / "novelty.npz", predictor, learner))
        view = TickView(method, state, follower, ctrl, tick, t_start, spec, tsk)
        try:
            while outcome is None:
                view.state, view.tick = state, tick
                event = None
                if phase is None:
                    for o in obs:
                        o.before(view)
                    pending = method.update(sim, state, tick, timings)
                    if pending is not None:                  # the learner asks: stop, then ask
                        state = brake(state)
                        save("ask", pending)
                if phase != "event" and pending is not None:
                    try:
                        event = method.answer(pending, timings)
                    except AnnotatorError as exc:            # its confirmed labels are in the session
                        outcome, reason = "error", str(exc)
                        break
                phase = pending = None
                if event is not None:
                    pause_wall += event.annotation_wall_s + event.retrain_s
                    labelling += event.annotation_s
                    retrain += event.retrain_s
                    n_images += 1 if event.n_labels and not event.quit else 0
                    n_labels += event.n_labels
                    label_events.append({"t": float(state.t), "x": float(state.pose[0]), "y": float(state.pose[1]),
                                         "frame": event.frame_id, "labels": event.n_labels,
                                         "annotation_s": event.annotation_s, "retrain_s": event.retrain_s,
                                         "reason": event.reason, "quit": event.quit})
                    if event.quit:
                        log(f"  t={state.t - t_start:6.1f} s  quit while labelling frame {event.frame_id} "
                            f"({event.n_labels} of its labels confirmed; every confirmed label is saved)")
                        outcome, reason = "quit", "the annotator quit"
                        break
                    log(f"  t={state.t - t_start:6.1f} s  labelled image {n_images} (frame {event.frame_id}): "
                        f"{event.n_labels} label(s), annotation {event.annotation_s:.1f} s, retrain "
                        f"{event.retrain_s:.2f} s ({_log_reason(event, predictor)})")
                    save("event")
                if crash_info:
                    outcome, reason = "crash", f"collision with {crash_info.get('with') or 'an obstacle'}"
                    break
                trav, origin, res = method.bev()
                t0 = time.perf_counter()
                v, w = ctrl.solve(state.pose, follower.current, trav, origin, res, method.traction())
                timings.add("control", time.perf_counter() - t0)
                if reroute is not None:
                    mp = method.map
                    drive_t = float(state.t) - t_start
                    can_ask = predictor.can_request and drive_t - last_reroute >= triggers.reroute_interval_s
                    culprit = reroute.update(drive_t, ctrl.guide, ctrl.guide_goal, state.pose[:2], trav,
                                             method.traction(), origin, res,
                                             lambda: flat_ground(mp.elevation, mp.known_mask(), mp.config.ground_height),
                                             can_ask=can_ask)
                    if culprit is not None:
                        # new views closed the way: ask about the cell that did it, in the first frame
                        # of the next few seconds that shows it
                        target = (float(culprit[0]), float(culprit[1]), mp.height_at(culprit))
                        predictor.request(AskRequest(Reason.REROUTE, target,
                                                     tick + int(round(REROUTE_LOOK_S / sc.control_dt))))
                        last_reroute = drive_t
                view.state = state
                for o in obs:
                    o.tick(view)
                state = physics(v, w)
                tick += 1
                drive_t = float(state.t) - t_start
                if follower.update(state.pose[:2], state.t):
                    sim.step(0.0, 0.0, sc.control_dt)
                    outcome = "success"
                    break
                if crash_info or state.crashed:
                    outcome, reason = "crash", f"collision with {state.crash_with or crash_info.get('with') or 'an obstacle'}"
                    break
                outcome, reason, stuck_since = _stuck(cfg, state, traj, t_start, tick, stuck_since)
                if outcome is not None:
                    break
                if drive_t > timeout:
                    outcome, reason = "timeout", f"timeout after {timeout:.0f} s"
                    break
                wall = time.perf_counter() - wall0 - pause_wall
                status.update(f"[{cfg.method}] t={drive_t:6.1f} s  v={float(state.vel[0]):4.2f} m/s  "
                              f"wp {follower.index + 1}/{len(follower.waypoints)} "
                              f"{follower.distance(state.pose[:2]):5.1f} m  {_labels_text(method, n_labels, n_images)}  "
                              f"RTF {drive_t / wall if wall > 0 else 0.0:4.2f}", drive_t)
        except KeyboardInterrupt:                  # Ctrl-C while driving: as `q` at a prompt
            outcome, reason = "quit", "interrupted (Ctrl-C)"
        status.close()
        wall_total = time.perf_counter() - wall0
        drive_t = float(state.t) - t_start
        if learner is not None:
            tot = learner.totals()
            n_images, n_labels = tot["images_labelled"], tot["labels"]
        path = np.array([[r[1], r[2]] for r in traj])
        path_len = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0
        ticks = max(tick, 1)
        per_tick = {s: round(1e3 * getattr(timings, s) / ticks, 3) for s in STAGES}
        per_tick["total"] = round(sum(per_tick[s] for s in STAGES), 3)
        per_call = {s: round(1e3 * getattr(timings, s) / max(timings.calls[s], 1), 3) for s in STAGES}
        driving_wall = wall_total - pause_wall
        asks: dict[str, int] = {}
        for e in label_events:
            if e["labels"] and not e["quit"]:
                asks[e["reason"]] = asks.get(e["reason"], 0) + 1
        result = EpisodeResult(
            world=spec.name, task=tsk.name, method=cfg.method, seed=cfg.seed,
            success=outcome == "success", outcome=outcome, failure_reason=reason,
            waypoints_reached=follower.index, waypoints_total=len(follower.waypoints),
            drive_time_s=round(drive_t, 3), labelling_time_s=round(labelling, 3), retrain_time_s=round(retrain, 3),
            elapsed_s=round(drive_t + labelling + retrain, 3), images_annotated=n_images, labels=n_labels,
            path_length_m=round(path_len, 3), route_length_m=round(route_len, 3),
            shortest_path_m=None if shortest is None else round(shortest, 3), timeout_s=round(timeout, 3),
            wall_time_s=round(wall_total, 3), pause_wall_s=round(pause_wall, 3),
            real_time_factor=round(drive_t / driving_wall, 3) if driving_wall > 0 else 0.0,
            ticks=tick, stage_ms_per_tick=per_tick, stage_ms_per_call=per_call, label_events=label_events,
            failure_pose=None if outcome == "success" else [float(v) for v in state.pose],
            trajectory=traj, asks=asks, backbone=_backbone_name(method), notes=notes,
            out_dir=str(out_dir) if out_dir is not None else None, environment=environment(), code=code_version(),
            config=outcome_record(cfg), method_stats=_method_stats(method))
        if out_dir is not None:
            tmp = out_dir / "result.json.tmp"
            tmp.write_text(result.to_json())
            os.replace(tmp, out_dir / "result.json")
        view.state = state
        for o in obs:
            o.end(view, result)
        if learner is not None and learner.store is not None:
            learner.store.close()
        if drive is not None and outcome not in ("quit", "error"):
            drive.remove()                    # the episode is over: nothing to drive on from
        return result
    finally:
        sim.close()
        restore_workers()
        if threads_before is not None:
            import torch

            torch.set_num_threads(threads_before)


def _stuck(cfg: RunConfig, state, traj, t_start: float, tick: int, stuck_since):
    """(outcome, reason, stuck_since): "stuck" when every pose of the last stuck_time seconds lies
    within stuck_radius of the current one (a detour that moves away from the goal is not stuck;
    oscillating in place is), or the simulator's stuck flag held for a quarter of stuck_time."""
    lim = cfg.limits
    if float(state.t) - t_start >= lim.stuck_time and tick % 5 == 0:
        here = np.asarray(state.pose[:2], float)
        window = np.array([r[1:3] for r in traj[-int(lim.stuck_time / cfg.sim.control_dt) - 1:]])
        if np.hypot(*(window - here).T).max() < lim.stuck_radius:
            return "stuck", f"moved less than {lim.stuck_radius:g} m in {lim.stuck_time:.0f} s on {state.terrain}", None
    if getattr(state, "stuck", False):
        stuck_since = stuck_since if stuck_since is not None else float(state.t)
        if float(state.t) - stuck_since > lim.stuck_time / 4:
            return "stuck", f"stuck on {state.terrain}", stuck_since
        return None, None, stuck_since
    return None, None, None


def _wvn_demo(cfg: RunConfig, spec, tsk, sim, predictor, log):
    """WVN (5 min): the seeded teleoperation tour, then the task from its start (wvn/demo.py)."""
    from ..wvn.demo import demo_tour, run_demo

    wc = cfg.wvn
    tour = demo_tour(spec, tsk, cfg.seed, length=1.2 * wc.demo_s * wc.demo_speed)
    log(f"WVN demonstration: {wc.demo_s:.0f} s of teleoperation on a {len(tour)}-point tour")
    stats = run_demo(sim, predictor, tour, tsk.start, wc.demo_s, wc.demo_speed, wc.demo_yaw_rate,
                     cfg.sim.control_dt, cfg.sim.perception_every)
    predictor.end_demo(stats)
    d = predictor.demo_stats
    log(f"WVN demonstration: {d['time_s']:.0f} s, {d['path_m']:.0f} m, {d['labelled_nodes']} of "
        f"{d['mission_nodes']} images labelled, {d['train_steps']} training steps ({d['wall_s']:.0f} s wall)")
    return sim.reset(tsk.start)


def _labels_text(method, n_labels: int, n_images: int) -> str:
    """The status line's labels: a person's, or the images WVN labelled itself."""
    graph = getattr(getattr(method, "predictor", None), "graph", None)
    if graph is not None:
        return f"self-labelled {len(graph.valid_nodes())} img"
    return f"labels {n_labels} ({n_images} img)"


def _method_stats(method) -> dict:
    fn = getattr(getattr(method, "predictor", None), "stats", None)
    return fn() if callable(fn) else {}


def _backbone_name(method) -> str | None:
    pred = getattr(method, "predictor", None)
    if getattr(pred, "backbone", None) is not None:
        return pred.backbone.name
    model = getattr(pred, "model", None) or getattr(getattr(pred, "learner", None), "model", None)
    return getattr(getattr(model, "backbone", None), "name", None)


def check_output_dir(out: str | Path, resume: bool) -> None:
    """A folder that holds a labelling session is continued with --resume, never overwritten."""
    if not resume and (Path(out) / "session" / "session.json").exists():
        raise UserError(f"{out}: holds a labelling session already; continue it with --resume {out} "
                        f"or choose another -o")
