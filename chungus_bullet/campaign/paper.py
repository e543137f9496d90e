"""The paper's numbers (CHUNGUS, RA-L 2025, Tables I-IV), printed beside ours."""
from __future__ import annotations

TASKS = ("forest", "warehouse", "lot", "dark_lot", "dark_lot_star")
TASK_NAMES = {"forest": "Forest", "warehouse": "Warehouse", "lot": "Lot", "dark_lot": "Dark Lot",
              "dark_lot_star": "Dark Lot*"}

# Table I: success rate [%], median time over successes [s] (labelling time [s]) per task
NAVIGATION = {
    "Blind": {t: (0, None, None) for t in TASKS},
    "LiDAR": dict(zip(TASKS, [(0, None, None), (60, 53.17, None), (10, 69.45, None), (10, 60.44, None),
                              (90, 54.04, None)])),
    "WVN": dict(zip(TASKS, [(10, 75.50, None), (40, 53.97, None), (30, 64.27, None), (10, 74.70, None),
                            (20, 55.37, None)])),
    "WVN (5 min)": dict(zip(TASKS, [(80, 71.62, None), (80, 58.13, None), (100, 66.32, None), (90, 65.19, None),
                                    (100, 57.31, None)])),
    "CHUNGUS a=1": dict(zip(TASKS, [(90, 130.46, 53.61), (100, 131.75, 68.99), (90, 132.14, 63.24),
                                    (90, 131.27, 60.07), (100, 115.06, 51.94)])),
    "CHUNGUS a=2": dict(zip(TASKS, [(70, 94.30, 22.70), (90, 85.76, 30.66), (80, 86.09, 18.20),
                                    (70, 93.34, 22.36), (90, 86.05, 28.48)])),
    "Big CHUNGUS": dict(zip(TASKS, [(100, 68.40, None), (100, 53.98, None), (100, 64.05, None),
                                    (100, 62.60, None), (100, 56.56, None)])),
}

# Table III: (success [%], median images annotated, median time [s]) per task and labelling method
ABLATION = {
    "lot": {"Smart a=1": (90, 20, 132.14), "Random a=2": (70, 8, 87.92), "Smart a=2": (80, 7.5, 86.09),
            "Smart-Both a=2": (50, 7, 88.06), "Manual a=2": (80, 8.5, 111.94), "Smart a=3": (60, 5.5, 77.71)},
    "warehouse": {"Smart a=1": (100, 26, 131.75), "Random a=2": (70, 11, 91.00), "Smart a=2": (90, 9, 85.76),
                  "Smart-Both a=2": (70, 10, 86.72), "Manual a=2": (90, 10, 122.60), "Smart a=3": (80, 7.5, 77.37)},
}

# Table II: mean over the four environments (accuracy, F1, ROC-AUC, PR-AUC)
NOVELTY = {"l2": (0.917, 0.937, 0.989, 0.996), "cosine": (0.912, 0.933, 0.987, 0.995)}

# Table IV: Big CHUNGUS, sim -> sim (HDR_0.1, HDR_0.25, HDR_0.5)
HDR = (0.152, 0.107, 0.267)
