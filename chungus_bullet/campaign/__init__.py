"""`chungus-bullet campaign`: the paper's tables by one command each, on a process pool or Ray
(docs/ARCHITECTURE.md, "Campaigns").

    plan.py      what a campaign runs: one job per episode, keyed by its resolved config
    backends.py  where the jobs run: a local process pool or Ray tasks
    runner.py    runs the jobs: reuse, retry, stream results to results.jsonl, progress
    stats.py     Wilson intervals, the exact sign test, medians
    paper.py     the paper's numbers, to print beside ours
    report.py    table.md / table.csv / figure.png from results.jsonl
    datasets.py  the novelty and HDR tables (a dataset from a fresh seed, a head, the evals)
    commands.py  the command
"""
