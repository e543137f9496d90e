"""chungus-bullet: headless PyBullet simulator and toolkit for CHUNGUS, human-in-the-loop
traversability learning (see ../shared/DESIGN.md and docs/ARCHITECTURE.md)."""

__version__ = "0.1.0"
