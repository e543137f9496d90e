"""Replay the novelty trigger over recorded episodes: how many images would it have asked?

An episode run with `output.record_novelty` writes novelty.npz: every frame the HiL learner
looked at, with the class token its novelty check used. `novelty_report` re-runs the trigger
(`perception.novelty.replay`) over those exact token sequences: first it checks that the replay
gives back the episode's own asks (the other triggers' asks - unfamiliar, reroute, ... - are
replayed as they were: they add their token to the index too); then it prints, per episode, how
many images variants of the trigger would have asked on the same frames. A replay keeps the
frames fixed: it tells how sensitive the count is, not where the robot would have driven.

    chungus-bullet campaign navigation --methods chungus --tasks lot:lot --seeds 0-3 \\
        --set output.record_novelty=true -o runs/nov
    chungus-bullet inspect novelty runs/nov
"""
from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..perception.novelty import replay

SECOND_AT = (2, 3, 5)          # the second image asked at the k-th frame looked at, not the 1st after the first


def find_records(paths) -> list[Path]:
    """The novelty.npz files of `paths`: files as given, an episode folder's, or all below a folder."""
    files = []
    for r in paths:
        p = Path(r)
        if p.is_file():
            files.append(p)
        elif (p / "novelty.npz").is_file():
            files.append(p / "novelty.npz")
        elif p.is_dir():
            files += sorted(p.rglob("novelty.npz"))
        else:
            raise UserError(f"{r}: no such file or folder")
    if not files:
        raise UserError(f"no novelty.npz under {' '.join(map(str, paths))} "
                        "(run episodes with --set output.record_novelty=true)")
    return files


def load(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def variants(rec: dict) -> tuple[list[int], dict[str, int]]:
    """(the replay's asks as the episode ran, images asked per variant of the trigger) on the
    recorded frames; the other triggers' asks are kept as they were."""
    tok, alpha = rec["token"], float(rec["alpha"])
    kw = {"forced": [i for i in np.flatnonzero(rec["asked"]) if rec["reason"][i] != "novel"],
          "prior": rec.get("prior")}
    gap = int(rec.get("second_gap", 1))          # records from before second_gap: 1
    n = len(tok)
    new = ~rec["known"] if "known" in rec else np.ones(n, bool)      # a resumed run's labelled frames
    counts = {f"alpha {a:g}": len(replay(tok, a, **kw, check=new, second_gap=gap)) for a in (1.5, 2.0) if a != alpha}
    counts["cosine"] = len(replay(tok, alpha, "cosine", **kw, check=new, second_gap=gap))
    for k in SECOND_AT:
        check = new.copy()
        check[1:k] = False
        counts[f"2nd at frame {k}"] = len(replay(tok, alpha, **kw, check=check))
    check = np.zeros(n, bool)
    check[::2] = new[::2]
    counts["every 2nd frame"] = len(replay(tok, alpha, **kw, check=check, second_gap=gap))
    return replay(tok, alpha, **kw, check=new, second_gap=gap), counts


def episode_row(path: Path) -> tuple:
    """(episode, group, frames, asked, novel, replay = episode, variant counts) of one record."""
    if not zipfile.is_zipfile(path):
        raise UserError(f"{path}: not a novelty record (not an .npz file)")
    try:
        rec = load(path)
        asks, counts = variants(rec)
        asked = [int(i) for i in np.flatnonzero(rec["asked"])]
        novel = int(sum(rec["reason"][i] == "novel" for i in asked))
    except (OSError, EOFError, KeyError, IndexError, TypeError, ValueError, zipfile.BadZipFile) as e:
        raise UserError(f"{path}: not a novelty record ({type(e).__name__}: {e})") from None
    # a campaign's layout: OUT/episodes/world-task/row/seedN -> medians per OUT/world-task/method
    return str(path.parent), str(path.parent.parent), len(rec["token"]), len(asked), novel, asks == asked, counts


def novelty_report(paths, out=None) -> int:
    """Print the per-episode table (and medians per group with more than one episode) to `out`
    (default stdout); 1 when an episode replays to other asks than it made, else 0."""
    out = out or sys.stdout
    rows = [episode_row(f) for f in find_records(paths)]
    header = list(rows[0][6])
    print("| episode | frames | asked (novel) | replay = episode | " + " | ".join(header) + " |", file=out)
    print("|" + "---|" * (len(header) + 4), file=out)
    for name, _, frames, asked, novel, same, counts in rows:
        print(f"| {name} | {frames} | {asked} ({novel}) | {'yes' if same else '**no**'} | "
              + " | ".join(str(counts.get(k, '')) for k in header) + " |", file=out)
    if len(rows) > 1:
        print(file=out)
        print("| median over | episodes | asked | " + " | ".join(header) + " |", file=out)
        print("|" + "---|" * (len(header) + 3), file=out)
        for g in dict.fromkeys(r[1] for r in rows):
            sel = [r for r in rows if r[1] == g]
            med = [np.median([r[3] for r in sel])] + [np.median([r[6].get(k, np.nan) for r in sel]) for k in header]
            print(f"| {g} | {len(sel)} | " + " | ".join(f"{m:g}" for m in med) + " |", file=out)
    bad = sum(not r[5] for r in rows)
    if bad:
        print(f"warning: {bad} episode(s) replayed to other asks than they made", file=sys.stderr)
    return 1 if bad else 0
