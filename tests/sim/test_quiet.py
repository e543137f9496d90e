"""pybullet's own C prints stay out of the user's output (sim/quiet.py), behind a debug switch."""
import json
import os
import subprocess
import sys
from pathlib import Path

from ..nav.worlds import corridor_world

REPO = Path(__file__).resolve().parents[2]
SCRIPT = """
import sys
from chungus_bullet.sim.simulator import SimConfig, Simulator
from chungus_bullet.sim.worldspec import load_world
spec = load_world(sys.argv[1])
sim = Simulator(spec, SimConfig(renderer="auto"))
sim.reset(spec.task(None).start)
sim.camera(); sim.camera()
print("ours")
sim.close()
"""


def test_pybullet_prints_nothing_unless_asked(tmp_path):
    world = tmp_path / "corridor.json"
    world.write_text(json.dumps(corridor_world()))
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    env.pop("CHUNGUS_DEBUG_PYBULLET", None)
    quiet = subprocess.run([sys.executable, "-c", SCRIPT, str(world)], capture_output=True, text=True, env=env)
    assert quiet.returncode == 0, quiet.stderr
    assert quiet.stdout == "ours\n" and quiet.stderr == ""
    loud = subprocess.run([sys.executable, "-c", "import chungus_bullet.sim"], capture_output=True, text=True,
                          env={**env, "CHUNGUS_DEBUG_PYBULLET": "1"})
    assert "pybullet build time" in loud.stdout + loud.stderr
