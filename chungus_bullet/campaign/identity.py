"""Result identity: which settings can change an episode, so whether a stored result is the one a
config would give (docs/ARCHITECTURE.md, "The config tree").

    counts("hil.alpha", "chungus")        # True: it can change a CHUNGUS episode
    mismatch(stored_config, cfg)          # [] when result.json's `config` is what cfg would run
    job_key(cfg)                          # a campaign's digest of every setting that counts
    tag(cfg)                              # "hil.alpha=2,hil.selection=smart-both"

A result records the whole resolved tree (run/config.py `outcome_record`); these rules read it.
"""
from __future__ import annotations

import functools
import hashlib
import json
import re

from ..run.config import RunConfig, diff, flatten, outcome_record, to_dict

# settings that cannot change what an episode does: left out when results are compared
NOT_OUTCOME = ("output.", "perception.torch_threads", "perception.workers")
# sections only some methods read: for the others they cannot change an episode
METHOD_SECTIONS = {"wvn.": ("wvn", "wvn-5min")}
# settings added after results were recorded, whose default does what the code did before them: at
# that default they are left out of a result's identity (campaign keys, mismatch), so the results
# made before them still count
LATER_KEYS = ("perception.dinov2_precision", "perception.dinov2_input", "perception.last_stage")


@functools.lru_cache(maxsize=1)
def _defaults() -> dict:
    return flatten(to_dict(RunConfig(), none=None))


def counts(key: str, method: str, value=None) -> bool:
    """Whether the dotted setting `key` (set to `value`) can change an episode of `method`."""
    if key.startswith(NOT_OUTCOME[0]) or key in NOT_OUTCOME[1:]:
        return False
    if key in LATER_KEYS and value == _defaults()[key]:
        return False
    return not any(key.startswith(p) and method not in ms for p, ms in METHOD_SECTIONS.items())


def mismatch(stored: dict | None, cfg: RunConfig) -> list[str]:
    """What differs between a stored result's `config` and `cfg`, on the settings that can change
    an episode: ["hil.selection: 'smart-both', not 'smart'", ...]."""
    if not isinstance(stored, dict) or "sim" not in stored:
        return ["it was run before configs were recorded in full"]
    have, want = flatten(stored), flatten(outcome_record(cfg))
    out = []
    for k, v in want.items():
        if not counts(k, cfg.method, v):
            continue
        if k in have and have[k] != v:
            out.append(f"{k}: {have[k]!r}, not {v!r}")
        elif k not in have:
            out.append(f"{k}: not recorded, not {v!r}")
    return out


def job_key(cfg: RunConfig) -> str:
    """A digest of every setting that can change `cfg`'s episode (a campaign job's key)."""
    rec = {k: v for k, v in flatten(outcome_record(cfg)).items() if counts(k, cfg.method, v)}
    return hashlib.sha1(json.dumps(rec, sort_keys=True).encode()).hexdigest()[:16]


def tag(cfg: RunConfig, skip=("world", "task", "method", "seed")) -> str:
    """A folder-name tag of the settings that differ from the defaults and can change an episode:
    "hil.alpha=2,hil.selection=smart-both" ("" for the defaults). `skip`: keys, or prefixes ending
    in "." (whole sections), left out."""
    parts = []
    for k, v in diff(cfg).items():
        if any(k == s or (s.endswith(".") and k.startswith(s)) for s in skip) or not counts(k, cfg.method, v):
            continue
        text = f"{v:g}" if isinstance(v, float) else json.dumps(v) if isinstance(v, list) else str(v)
        parts.append(f"{k}={re.sub(r'[^A-Za-z0-9._+-]', '_', text)}")
    return ",".join(parts)


__all__ = ["NOT_OUTCOME", "METHOD_SECTIONS", "LATER_KEYS", "counts", "mismatch", "job_key", "tag"]
