"""What a campaign runs: one job per episode, keyed by its resolved config.

A table row (a method, or a labelling method and alpha) is a set of config keys laid over the
campaign's base config (`--config` / `--set`); a job is that row on one preset task with one seed
and the scripted oracle. Its key is a digest of every setting that can change the episode, so a
finished episode is reused exactly when it would be run again the same way, and two configs never
share a folder.
"""
from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from pathlib import Path

from ..run.config import RunConfig, to_dict
from .identity import job_key

# Table I rows: name -> (label, config keys)
NAVIGATION_ROWS = {
    "blind": ("Blind", {"method": "blind"}),
    "lidar": ("LiDAR", {"method": "lidar"}),
    "wvn": ("WVN", {"method": "wvn"}),
    "wvn-5min": ("WVN (5 min)", {"method": "wvn-5min"}),
    "chungus": ("CHUNGUS a=1", {"method": "chungus", "hil.alpha": 1.0}),
    "chungus-a2": ("CHUNGUS a=2", {"method": "chungus", "hil.alpha": 2.0}),
    "big-chungus": ("Big CHUNGUS", {"method": "big-chungus"}),
    "gt-vision": ("gt-vision", {"method": "gt-vision"}),
}
NAVIGATION_DEFAULT = ("blind", "lidar", "wvn", "wvn-5min", "chungus", "chungus-a2", "big-chungus")

# Table III rows: labelling method x alpha (CHUNGUS)
ABLATION_ROWS = {
    "smart-a1": ("Smart a=1", {"hil.selection": "smart", "hil.alpha": 1.0}),
    "random-a2": ("Random a=2", {"hil.selection": "random", "hil.alpha": 2.0}),
    "smart-a2": ("Smart a=2", {"hil.selection": "smart", "hil.alpha": 2.0}),
    "smart-both-a2": ("Smart-Both a=2", {"hil.selection": "smart-both", "hil.alpha": 2.0}),
    "manual-a2": ("Manual a=2", {"hil.selection": "manual", "hil.alpha": 2.0}),
    "smart-a3": ("Smart a=3", {"hil.selection": "smart", "hil.alpha": 3.0}),
}
ABLATION_DEFAULT = tuple(ABLATION_ROWS)
ABLATION_TASKS = (("lot", "lot"), ("warehouse", "warehouse"))


@dataclass(frozen=True)
class Job:
    key: str               # digest of the settings that can change the episode
    row: str               # the table row it belongs to ("CHUNGUS a=1")
    world: str
    task: str
    seed: int
    config: dict           # the resolved tree (to_dict), output.dir = the episode folder
    folder: str            # the episode folder, relative to the campaign folder

    def to_dict(self) -> dict:
        return asdict(self)


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-").lower()


def plan(rows: dict, names, tasks, seeds, base: RunConfig, root: str = ".") -> list[Job]:
    """One Job per (row, task, seed), seed by seed, rows in the order given."""
    jobs = []
    for seed in seeds:                 # seed by seed: a campaign stopped early has whole seeds of every row
        for name in names:
            label, keys = rows[name]
            for world, task in tasks:
                cfg = base.updated({**keys, "world": world, "task": task, "seed": int(seed), "hil.annotator": "oracle",
                                    "output.status": False, "output.snapshots": False})
                key = job_key(cfg)
                place = Path(world).stem if str(world).endswith(".json") else world    # a world file: its name
                folder = f"episodes/{place}-{task}/{slug(label)}-{key[:8]}/seed{seed}"
                cfg = cfg.updated({"output.dir": f"{root}/{folder}"})
                jobs.append(Job(key, label, world, task, int(seed), to_dict(cfg), folder))
    return jobs


def parse_seeds(items) -> list[int]:
    """["0-9"], ["0", "3", "5-6"] -> [0, ..., 9], [0, 3, 5, 6]."""
    from ..errors import UserError

    out = []
    for it in items:
        for part in str(it).split(","):
            try:
                if "-" in part:
                    a, b = part.split("-", 1)
                    out.extend(range(int(a), int(b) + 1))
                elif part:
                    out.append(int(part))
            except ValueError:
                raise UserError(f"--seeds {it}: expected N, N-M or a list of them") from None
    if not out or min(out) < 0:
        raise UserError(f"--seeds {' '.join(map(str, items))}: give seeds >= 0")
    return out
