"""Replay the novelty trigger over recorded episodes: how many images would it have asked?

An episode run with `output.record_novelty` (`run` or `campaign ... --set output.record_novelty=true`) writes novelty.npz:
every frame the HiL learner looked at, with the class token its novelty check used. This tool
re-runs the trigger (`perception.novelty.replay`) over those exact token sequences:

- first it checks that the replay gives back the episode's own asks (the other triggers' asks -
  unfamiliar, reroute, ... - are replayed as they were: they add their token to the index too);
- then it prints, per episode, how many images variants of the trigger would have asked on the
  same frames: alpha, the cosine index, the second image asked later, every second frame looked at.

A replay keeps the frames fixed: it cannot say where the robot would have driven, or whether it
would still have reached the goal, with fewer labels. It tells how sensitive the count is.

    .venv/bin/chungus-bullet campaign navigation --methods chungus --tasks lot:lot --seeds 0-3 --set output.record_novelty=true -o runs/nov
    .venv/bin/python tools/diag_novelty.py runs/nov
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from chungus_bullet.perception.novelty import replay  # noqa: E402

SECOND_AT = (2, 3, 5)          # the second image asked at the k-th frame looked at, not the 1st after the first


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="episode folders with novelty.npz, or folders to search below")
    args = ap.parse_args(argv)
    files = []
    for r in args.runs:
        p = Path(r)
        if p.is_file():
            files.append(p)
        elif (p / "novelty.npz").is_file():
            files.append(p / "novelty.npz")
        elif p.is_dir():
            files += sorted(p.rglob("novelty.npz"))
        else:
            print(f"error: {r}: no such file or folder", file=sys.stderr)
            return 2
    if not files:
        print("error: no novelty.npz found (run episodes with --set output.record_novelty=true)", file=sys.stderr)
        return 2
    rows, header = [], None                  # (episode, group, frames, asked, novel, same, counts)
    for f in files:
        try:
            rec = load(f)
            asks, counts = variants(rec)
        except (OSError, KeyError, ValueError) as e:
            print(f"error: {f}: not a novelty record ({e})", file=sys.stderr)
            return 2
        asked = list(np.flatnonzero(rec["asked"]))
        novel = int(sum(rec["reason"][i] == "novel" for i in asked))
        # a campaign's layout: OUT/episodes/world-task/row/seedN -> medians per OUT/world-task/method
        rows.append((str(f.parent), str(f.parent.parent), len(rec["token"]), len(asked), novel, asks == asked, counts))
        header = header or list(counts)
    print("| episode | frames | asked (novel) | replay = episode | " + " | ".join(header) + " |")
    print("|" + "---|" * (len(header) + 4))
    for name, _, frames, asked, novel, same, counts in rows:
        print(f"| {name} | {frames} | {asked} ({novel}) | {'yes' if same else '**no**'} | "
              + " | ".join(str(counts[k]) for k in header) + " |")
    if len(rows) > 1:
        print()
        print("| median over | episodes | asked | " + " | ".join(header) + " |")
        print("|" + "---|" * (len(header) + 3))
        for g in dict.fromkeys(r[1] for r in rows):
            sel = [r for r in rows if r[1] == g]
            med = [np.median([r[3] for r in sel])] + [np.median([r[6][k] for r in sel]) for k in header]
            print(f"| {g} | {len(sel)} | " + " | ".join(f"{m:g}" for m in med) + " |")
    bad = sum(not r[5] for r in rows)
    if bad:
        print(f"warning: {bad} episode(s) replayed to other asks than they made", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
