"""sim/taskcheck.py: each rule of the generation-time task check says why it rejects a task."""
import numpy as np

from chungus_bullet.sim.taskcheck import check_task, strip_samples
from chungus_bullet.sim.worldspec import Task

from .test_simulator import small_spec

TREE = {"class": "tree", "mesh": "tree", "pose": [4.0, 0.0, 0.0, 0.0]}              # on the line
BLOCK = {"class": "parking_block", "mesh": "block", "pose": [7.0, 2.0, 0.0, 0.0]}    # 2 m beside it
MUD_FAR = {"class": "mud", "shape": "rect", "center": [5.0, -12.0], "size": [4.0, 2.0]}
MUD_NEAR = {"class": "mud", "shape": "rect", "center": [5.0, -2.5], "size": [4.0, 1.0]}
EAST = Task("east", (0.0, 0.0, 0.0), ((10.0, 0.0),))


def test_a_tree_on_the_line_and_a_block_beside_it_is_a_task():
    chk = check_task(small_spec([TREE, BLOCK]), EAST)
    assert (chk.ok, chk.reason, chk.straight_hits) == (True, "ok", ["tree"])
    assert 10.0 < chk.route_length < 11.5 and chk.path is not None      # around the tree


def test_a_clear_straight_line_is_rejected_for_that_reason():
    chk = check_task(small_spec([BLOCK]), EAST)          # a low obstacle near, but nothing in the way
    assert (chk.ok, chk.reason, chk.straight_hits) == (False, "the straight line is clear", [])
    assert chk.route_length == 10.0


def test_each_other_rule_names_itself():
    assert check_task(small_spec([TREE]), EAST).reason == "no low obstacle near the straight line"
    assert check_task(small_spec([TREE, BLOCK], [MUD_FAR]), EAST).reason == "no soft ground near the straight line"
    assert check_task(small_spec([TREE, BLOCK], [MUD_NEAR]), EAST).ok             # mud 2 m from the line
    blocked = check_task(small_spec([TREE, BLOCK]), Task("in", (4.0, 0.0, 0.0), ((10.0, 0.0),)))
    assert (blocked.ok, blocked.reason) == (False, "point [4.0, 0.0] is blocked")


def test_strip_samples_cover_the_band_either_side():
    pts = strip_samples(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.5, step=0.5)
    assert pts.shape == (3 * 3, 2)                               # t in {0, .5, 1} x offset in {-.5, 0, .5}
    assert np.allclose(sorted(set(pts[:, 1].round(6))), [-0.5, 0.0, 0.5])
    assert np.allclose(sorted(set(pts[:, 0].round(6))), [0.0, 0.5, 1.0])
