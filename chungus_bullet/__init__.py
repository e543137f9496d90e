"""chungus-bullet: headless PyBullet simulator and toolkit for CHUNGUS, human-in-the-loop
traversability learning (docs/ARCHITECTURE.md; the paper: CHUNGUS, RA-L 2025)."""

__version__ = "0.1.0"
