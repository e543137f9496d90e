"""One episode: config -> world + task + method + annotator -> EpisodeResult (and a folder).

    result = run_episode(RunConfig(method="chungus", seed=0).updated({"output.dir": "runs/x"}))

The episode is JackalNavEnv's (envs/jackal_nav.py: reset, step, and every ending, one rule each:
envs/endings.py); this module is the navigation policy stepping it and the bookkeeping around it
(docs/ARCHITECTURE.md, "One tick"). Per control tick (10 Hz):
    the method reads the env's sensors (camera every `sim.perception_every` ticks, LiDAR every
    `sim.lidar_every`) into its BEV map; if it wants to ask about the frame: brake to a stop, ask,
    retrain, fuse; MPPI (the same controller for every method) toward the env's current waypoint;
    the re-route trigger (nav/reroute.py) may hand the method an AskRequest; env.step(v, w).

The labelling and retraining pauses are charged to the episode clock but not to the driving time
and not to the real-time factor.
"""
from __future__ import annotations

import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..hil.annotators import AnnotatorError
from ..hil.asks import Reason
from ..nav.methods import MethodName
from ..nav.mppi import MPPI
from ..nav.reroute import RerouteDetector, RerouteTrigger
from ..progress import StatusLine
from ..provenance import code_version, environment
from ..seeding import SeedTree
from ..timing import STAGES, Timings, stage
from .config import RunConfig, outcome_record
from .factory import make_method
from .records import RecordTrajectory, RecordVideo, write_novelty_record, write_trajectory_png
from .result import EpisodeResult
from .snapshot import DriveSnapshot, drive_externals

REROUTE_LOOK_S = 5.0        # [s] a re-route ask waits this long for a frame that shows its cell

# the loop's state a drive snapshot keeps (run/snapshot.py), beside the env's and the trajectory
LOOP_STATE = ("label_events", "timings", "pause_wall", "labelling", "retrain", "n_images", "n_labels", "notes",
              "method", "ctrl", "reroute")


def run_episode(config: RunConfig = RunConfig(), world=None, *, resume: str | None = None, annotator=None,
                sim_factory=None, wrappers=()) -> EpisodeResult:
    """Run one episode. `world`: a WorldSpec instead of `config.world`; `resume`: a session folder
    to continue; `annotator`: an Annotator object instead of `config.hil.annotator`; `sim_factory`:
    (spec, config) -> a simulator instead of PyBullet's; `wrappers`: callables env -> a
    gymnasium.Wrapper laid over the env (outermost last). Writes `config.output.dir` when set."""
    from ..perception import workers
    from ..perception.train import torch_threads
    from ..sim.presets import resolve_world

    spec = world if world is not None else resolve_world(config.world)
    # torch's threads and the prediction's workers (perception/workers.py) for this episode
    with torch_threads(config.perception.torch_threads), workers.using(config.perception.workers):
        return Episode(config, spec, resume, annotator, sim_factory, wrappers).run()


class Episode:
    """The policy (the method's map -> MPPI) stepping a JackalNavEnv, with the episode's books."""

    def __init__(self, cfg: RunConfig, spec, resume, annotator, sim_factory, wrappers):
        from ..envs.jackal_nav import JackalNavEnv

        self.cfg, self.spec, self.task = cfg, spec, spec.task(cfg.task)
        self.out_dir = Path(cfg.output.dir) if cfg.output.dir is not None else None
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        self.status = StatusLine(cfg.output.status)
        self.log = self.status.message
        self.drive = DriveSnapshot(resume) if resume else None
        self.resumed = self.drive is not None and self.drive.exists()   # False: an older session, the drive starts again
        self.resume = resume
        self.method, self.notes, self.learner = make_method(cfg, spec, self.out_dir, self.log, resume=resume,
                                                            annotator=annotator, restore=not self.resumed)
        if self.drive is None and self.learner is not None and self.learner.store is not None:
            self.drive = DriveSnapshot(self.learner.store.root)
        seeds, sc = SeedTree(cfg.seed), cfg.sim
        self.ctrl = MPPI(replace(cfg.mppi, v_max=sc.max_speed, w_max=sc.max_yaw_rate, dt=sc.control_dt,
                                 seed=seeds.int_seed("mppi")))
        self.base = JackalNavEnv(world_spec=spec, task=cfg.task, config=cfg, sensors=self.method.sensors,
                                 sim_factory=sim_factory)
        env = self.record = RecordTrajectory(self.base)
        self.video = None
        if self.out_dir is not None and cfg.output.video:
            env = self.video = RecordVideo(env, self.method, self.ctrl, self.out_dir / "episode.mp4",
                                           1.0 / (sc.control_dt * sc.perception_every))
        for wrap in wrappers:
            env = wrap(env)
        self.env = env
        trig = cfg.hil.triggers
        self.reroute = (RerouteTrigger(RerouteDetector(radius=cfg.map.robot_radius, lethal=self.ctrl.config.lethal_threshold,
                                                       risky=self.ctrl.config.trav_threshold), trig.reroute_interval_s,
                                       int(round(REROUTE_LOOK_S / sc.control_dt)))
                        if self.learner is not None and trig.reroute else None)
        self.timings = Timings()
        self.label_events: list[dict] = []
        self.pause_wall = self.labelling = self.retrain = 0.0
        # a resumed session counts on from what it had (status line, image numbers)
        self.n_images, self.n_labels = ((len(self.learner.known), len(self.learner.labels))
                                        if self.learner is not None else (0, 0))
        self.outcome = self.reason = None          # the loop's own endings: quit, error
        self.wall_before = 0.0                     # [s] of driving wall time before a resume

    # ------------------------------------------------------------------ the loop
    def run(self) -> EpisodeResult:
        try:
            phase, pending = self._start()
            self.wall0 = time.perf_counter() - self.wall_before     # the RTF counts from the first tick
            with self.timings.active():
                try:
                    self._drive(phase, pending)
                except KeyboardInterrupt:          # Ctrl-C while driving: as `q` at a prompt
                    self.outcome, self.reason = "quit", "interrupted (Ctrl-C)"
            self.status.close()
            return self._finish()
        finally:
            self.env.close()

    def _start(self):
        """Reset the env (and WVN (5 min)'s demonstration first), or go on from a drive snapshot:
        (phase, pending ask) to go on from."""
        self.env.reset(seed=self.cfg.seed)
        if self.method.name is MethodName.WVN_5MIN:
            self._wvn_demo()
            self.env.reset()
        if not self.resumed:
            return None, None
        phase, L = self.drive.load(drive_externals(self.base.sim, self.learner), self.learner.model)
        for k in LOOP_STATE:
            setattr(self, k, L[k])
        self.record.trajectory = L["trajectory"]
        if self.video is not None:
            self.video.method, self.video.ctrl = self.method, self.ctrl
        self.learner = self.method.predictor.learner
        self.base.restore(L["env"])
        self.wall_before = L["wall"]
        st = self.base.state
        self.notes = [*self.notes, f"resumed at t={self.base.drive_time:.1f} s (tick {self.base.tick}) from {self.resume}"]
        self.log(f"resumed {self.resume}: the drive goes on at t={self.base.drive_time:.1f} s, "
                 f"({float(st.pose[0]):.2f}, {float(st.pose[1]):.2f}), {len(self.learner.known)} labelled "
                 f"images, {len(self.learner.labels)} labels" + ("; the interrupted ask first" if phase == "ask" else ""))
        return phase, L["pending"]

    def _drive(self, phase, pending) -> None:
        base, method = self.base, self.method
        while True:
            event = None
            if phase is None:
                pending = method.update(base.sensors, base.state)
                if pending is not None:                  # the method asks: stop, then ask
                    self.env.brake()
                    self._save("ask", pending)
            if phase != "event" and pending is not None:
                try:
                    event = method.answer(pending)
                except AnnotatorError as exc:            # its confirmed labels are in the session
                    self.outcome, self.reason = "error", str(exc)
                    return
            phase = pending = None
            if event is not None and not self._label_event(event):
                return
            if base.outcome is not None:                 # a collision while braking
                return
            trav, origin, res = method.bev()
            with stage("control"):
                v, w = self.ctrl.solve(base.state.pose, base.follower.current, trav, origin, res, method.traction())
            if self.reroute is not None:
                req = self.reroute.update(base.drive_time, base.tick, self.ctrl, base.state.pose[:2], method)
                if req is not None:                      # new views closed the way: ask about the cell
                    method.request(req)
            _, _, terminated, truncated, _ = self.env.step((v, w))
            if terminated or truncated:
                return
            self._status()

    def _label_event(self, event) -> bool:
        """Book a label event; False when the annotator quit."""
        st = self.base.state
        self.pause_wall += event.annotation_wall_s + event.retrain_s
        self.labelling += event.annotation_s
        self.retrain += event.retrain_s
        self.n_images += 1 if event.n_labels and not event.quit else 0
        self.n_labels += event.n_labels
        self.label_events.append({"t": float(st.t), "x": float(st.pose[0]), "y": float(st.pose[1]),
                                  "frame": event.frame_id, "labels": event.n_labels,
                                  "annotation_s": event.annotation_s, "retrain_s": event.retrain_s,
                                  "reason": event.reason, "quit": event.quit})
        t = self.base.drive_time
        if event.quit:
            self.log(f"  t={t:6.1f} s  quit while labelling frame {event.frame_id} "
                     f"({event.n_labels} of its labels confirmed; every confirmed label is saved)")
            self.outcome, self.reason = "quit", "the annotator quit"
            return False
        self.log(f"  t={t:6.1f} s  labelled image {self.n_images} (frame {event.frame_id}): "
                 f"{event.n_labels} label(s), annotation {event.annotation_s:.1f} s, retrain "
                 f"{event.retrain_s:.2f} s ({self._why(event)})")
        self._save("event")
        return True

    def _why(self, event) -> str:
        if event.reason == Reason.NOVEL.value:
            res = self.method.predictor.last_result
            return f"novel, threshold was {res.threshold if res is not None else float('nan'):.3g}"
        return Reason(event.reason).words

    def _status(self) -> None:
        base = self.base
        t, st = base.drive_time, base.state
        wall = time.perf_counter() - self.wall0 - self.pause_wall
        self.status.update(f"[{self.cfg.method}] t={t:6.1f} s  v={float(st.vel[0]):4.2f} m/s  "
                           f"wp {base.follower.index + 1}/{len(base.follower.waypoints)} "
                           f"{base.follower.distance(st.pose[:2]):5.1f} m  {self.method.status()}  "
                           f"RTF {t / wall if wall > 0 else 0.0:4.2f}", t)

    def _save(self, phase: str, pending=None) -> None:
        """The drive snapshot (run/snapshot.py): before an ask and after its label event."""
        if self.drive is None or not self.cfg.output.snapshots:
            return
        t0 = time.perf_counter()
        loop = {k: getattr(self, k) for k in LOOP_STATE}
        loop.update(trajectory=self.record.trajectory, pending=pending, env=self.base.snapshot(),
                    wall=time.perf_counter() - self.wall0)
        self.drive.save(phase, loop, drive_externals(self.base.sim, self.learner), self.learner)
        self.pause_wall += time.perf_counter() - t0          # a pause of the drive, as the ask is

    def _wvn_demo(self) -> None:
        """WVN (5 min): the seeded teleoperation tour in the env, before the task (wvn/demo.py)."""
        from ..wvn.demo import demo_tour, run_demo

        wc, predictor = self.cfg.wvn, self.method.predictor
        tour = demo_tour(self.spec, self.task, self.cfg.seed, length=1.2 * wc.demo_s * wc.demo_speed)
        self.log(f"WVN demonstration: {wc.demo_s:.0f} s of teleoperation on a {len(tour)}-point tour")
        stats = run_demo(self.env, predictor, tour, wc.demo_s, wc.demo_speed, wc.demo_yaw_rate)
        predictor.end_demo(stats)
        d = predictor.demo_stats
        self.log(f"WVN demonstration: {d['time_s']:.0f} s, {d['path_m']:.0f} m, {d['labelled_nodes']} of "
                 f"{d['mission_nodes']} images labelled, {d['train_steps']} training steps ({d['wall_s']:.0f} s wall)")

    # ------------------------------------------------------------------ the result
    def _finish(self) -> EpisodeResult:
        base, cfg, out_dir = self.base, self.cfg, self.out_dir
        outcome = self.outcome or base.outcome
        reason = self.reason if self.outcome else base.reason
        wall_total = time.perf_counter() - self.wall0
        if self.learner is not None:
            tot = self.learner.totals()
            self.n_images, self.n_labels = tot["images_labelled"], tot["labels"]
        traj = self.record.trajectory
        path = np.array([[r[1], r[2]] for r in traj])
        path_len = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0
        tm, ticks = self.timings, max(base.tick, 1)
        per_tick = {s: round(1e3 * getattr(tm, s) / ticks, 3) for s in STAGES}
        per_tick["total"] = round(sum(per_tick[s] for s in STAGES), 3)
        per_call = {s: round(1e3 * getattr(tm, s) / max(tm.calls[s], 1), 3) for s in STAGES}
        drive_t, driving_wall = base.drive_time, wall_total - self.pause_wall
        asks: dict[str, int] = {}
        for e in self.label_events:
            if e["labels"] and not e["quit"]:
                asks[e["reason"]] = asks.get(e["reason"], 0) + 1
        result = EpisodeResult(
            world=self.spec.name, task=self.task.name, method=cfg.method, seed=cfg.seed,
            success=outcome == "success", outcome=outcome, failure_reason=reason,
            waypoints_reached=base.follower.index, waypoints_total=len(base.follower.waypoints),
            drive_time_s=round(drive_t, 3), labelling_time_s=round(self.labelling, 3),
            retrain_time_s=round(self.retrain, 3), elapsed_s=round(drive_t + self.labelling + self.retrain, 3),
            images_annotated=self.n_images, labels=self.n_labels, path_length_m=round(path_len, 3),
            route_length_m=round(base.route_length, 3),
            shortest_path_m=None if base.shortest is None else round(base.shortest, 3),
            timeout_s=round(base.time_limit, 3), wall_time_s=round(wall_total, 3), pause_wall_s=round(self.pause_wall, 3),
            real_time_factor=round(drive_t / driving_wall, 3) if driving_wall > 0 else 0.0,
            ticks=base.tick, stage_ms_per_tick=per_tick, stage_ms_per_call=per_call, label_events=self.label_events,
            failure_pose=None if outcome == "success" else [float(v) for v in base.state.pose],
            trajectory=traj, asks=asks, backbone=self.method.backbone_name, notes=self.notes,
            out_dir=str(out_dir) if out_dir is not None else None, environment=environment(), code=code_version(),
            config=outcome_record(cfg), method_stats=self.method.stats())
        if out_dir is not None:
            tmp = out_dir / "result.json.tmp"
            tmp.write_text(result.to_json())
            os.replace(tmp, out_dir / "result.json")
            write_trajectory_png(out_dir / "trajectory.png", self.method, self.spec, self.task, result)
            rows = self.method.predictor.novelty_rows if self.learner is not None else None
            if rows is not None:
                hc = self.learner.config
                write_novelty_record(out_dir / "novelty.npz", rows, hc.alpha, self.method.predictor.novelty_prior,
                                     hc.second_gap)
        if self.learner is not None and self.learner.store is not None:
            self.learner.store.close()
        if self.drive is not None and outcome not in ("quit", "error"):
            self.drive.remove()                    # the episode is over: nothing to drive on from
        return result


def check_output_dir(out: str | Path, resume: bool) -> None:
    """A folder that holds a labelling session is continued with --resume, never overwritten."""
    if not resume and (Path(out) / "session" / "session.json").exists():
        raise UserError(f"{out}: holds a labelling session already; continue it with --resume {out} "
                        f"or choose another -o")
