"""The preset worlds (worlds/*.json, the paper's four environments) and how a world is named.

    spec = resolve_world("lot")                  # a preset, or a path to a world .json
    world = preset_for_task("dark_lot_star")     # the preset that has a task
"""
from __future__ import annotations

import os
from pathlib import Path

from ..errors import UserError

PRESETS = ("forest", "warehouse", "lot", "dark_lot")
DEFAULT_WORLD = "lot"
WORLDS_DIR = Path(__file__).resolve().parents[2] / "worlds"


def resolve_world(world: str | os.PathLike | None = None):
    """A preset name (forest | warehouse | lot | dark_lot) or a world .json path -> WorldSpec."""
    from .worldspec import load_world

    w = str(world if world is not None else DEFAULT_WORLD)
    if w in PRESETS:
        path = WORLDS_DIR / f"{w}.json"
        if path.exists():
            return load_world(path)
        from .generate import generate_world

        return generate_world(w, 0)
    if not w.endswith(".json") and not Path(w).exists():
        raise UserError(f"unknown world {w!r}: give a preset ({', '.join(PRESETS)}) or a world .json file")
    return load_world(w)


def preset_tasks() -> list[tuple[str, str]]:
    """(world, task) of every preset task, in the paper's order."""
    out = []
    for w in PRESETS:
        out.extend((w, t.name) for t in resolve_world(w).tasks)
    return out


def preset_for_task(task: str) -> str | None:
    """The preset that has a task of this name, or None."""
    for w, t in preset_tasks():
        if t == task:
            return w
    return None
