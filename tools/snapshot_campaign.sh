#!/usr/bin/env bash
# Copy a campaign's small results (results.jsonl, the tables, the figure; not the episode folders)
# into results/<name>/ for committing:  tools/snapshot_campaign.sh navigation runs/table1 table1
set -euo pipefail
kind=$1; src=$2; name=$3
cd "$(dirname "$0")/.."
.venv/bin/chungus-bullet campaign "$kind" --report -o "$src" > /dev/null
mkdir -p "results/$name"
cp "$src/results.jsonl" "$src/campaign.json" "results/$name/"
for f in table.md table.csv figure.png; do [ -f "$src/$f" ] && cp "$src/$f" "results/$name/"; done
.venv/bin/python tools/results_md.py
echo "results/$name: $(wc -l < "results/$name/results.jsonl") episodes"
