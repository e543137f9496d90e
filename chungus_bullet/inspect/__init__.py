"""`chungus-bullet inspect`: diagnostics a user runs on what an episode or a world gives
(the novelty record an episode wrote, WVN's traversability after its demonstration)."""
