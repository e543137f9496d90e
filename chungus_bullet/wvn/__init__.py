"""Wild Visual Navigation (Mattamala & Frey et al. 2024), the paper's self-supervised baseline, as a
traversability source for the camera map: supervision from proprioception, footprint
reprojection, the online head, and the 5-minute demonstration (docs/ARCHITECTURE.md, "WVN").

    chungus-bullet run --method wvn        # or wvn-5min; settings: the config tree's `wvn` section
"""
