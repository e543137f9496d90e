"""WVN episodes of a campaign (or episode folders): what WVN had and did, one line each.

    .venv/bin/python tools/diag_wvn.py runs/table1            # every WVN / WVN (5 min) episode in it
    .venv/bin/python tools/diag_wvn.py runs/x/seed0 --trace   # and its trace, every 5 s of the task

Columns: outcome and time; supervision nodes and labelled images (the task's own), training steps;
the confidence statistics (mu, sigma of the reconstruction error) at the end; in the last trace row,
the share of the ground half of the image WVN was confident about and its mean traversability there;
for WVN (5 min), the demonstration's path, labelled images and steps.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--trace", action="store_true")
    args = ap.parse_args(argv)
    files = []
    for f in args.folders:
        p = Path(f)
        files += [p / "result.json"] if (p / "result.json").is_file() else sorted(p.rglob("result.json"))
    print(f"{'task':14s} {'method':9s} {'seed':>4s} {'outcome':8s} {'time':>6s} {'sup':>5s} {'img':>4s} {'steps':>6s} "
          f"{'mu':>8s} {'sigma':>8s} {'conf':>5s} {'trav':>5s}  demo")
    for f in files:
        r = json.loads(f.read_text())
        if not str(r.get("method", "")).startswith("wvn"):
            continue
        st = r.get("method_stats") or {}
        last = (st.get("trace") or [{}])[-1]
        demo = st.get("demo")
        d = (f"{demo['path_m']:.0f} m, {demo['labelled_nodes']} img, {demo['train_steps']} steps"
             if demo else "")
        print(f"{r['task']:14s} {r['method']:9s} {r['seed']:4d} {r['outcome']:8s} {r['elapsed_s']:6.1f} "
              f"{st.get('supervision_nodes', 0):5d} {st.get('labelled_nodes', 0):4d} {st.get('train_steps', 0):6d} "
              f"{st.get('confidence_mu', 0):8.5f} {st.get('confidence_sigma', 0):8.5f} "
              f"{last.get('confident', float('nan')):5.2f} {last.get('trav', float('nan')):5.2f}  {d}"
              + (f"  [{r['failure_reason']}]" if r.get("failure_reason") else ""))
        if args.trace:
            for row in st.get("trace", []):
                print("    " + json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
