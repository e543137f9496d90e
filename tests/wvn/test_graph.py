"""WVN's footprint reprojection against the simulator's ground truth: the pixels a footprint
labels show the ground the robot drove over."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from chungus_bullet.sim.pixels import pixel_rays
from chungus_bullet.sim.simulator import SimConfig, Simulator
from chungus_bullet.wvn.config import WvnConfig
from chungus_bullet.wvn.graph import WvnGraph, footprint_polygon, project_polygon, scale_intrinsics
from chungus_bullet.wvn.segments import grid_segments

from ..sim.test_simulator import small_spec


def world_points(frame, grid_shape):
    """World (x, y, z) of each label-grid pixel's centre, from the frame's depth."""
    H, W = frame.depth.shape
    h, w = grid_shape
    rows = ((np.arange(h) + 0.5) * H / h).astype(int)
    cols = ((np.arange(w) + 0.5) * W / w).astype(int)
    d = frame.depth[np.ix_(rows, cols)]
    rx, ry = pixel_rays((H, W), frame.K)
    rx, ry = rx[np.ix_(rows, cols)], ry[np.ix_(rows, cols)]
    pc = np.stack([rx * d, ry * d, d], -1)
    T = np.asarray(frame.T_world_cam)
    return pc @ T[:3, :3].T + T[:3, 3]


def dist_to_path(xy, path):
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(((xy[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    q = a + t[..., None] * ab
    return np.hypot(*(xy[:, None] - q).transpose(2, 0, 1)).min(1)


@pytest.fixture(scope="module")
def drive():
    """A curving 12 m drive on open asphalt: the frames, mission nodes and the path."""
    sim = Simulator(small_spec(), SimConfig(renderer="tiny"), seed=0)
    cfg = WvnConfig(segmentation="grid")
    g = WvnGraph(cfg, (240, 424))
    frames, path = {}, []
    try:
        st = sim.reset((0.0, 0.0, 0.0))
        for tick in range(200):
            g.move(st.t, st.pose)
            g.add_supervision(st.t, st.pose, 0.7)
            path.append(np.asarray(st.pose[:2], float))
            if tick % 3 == 0 and g.wants_mission(st.pose):
                f = sim.camera()
                seg = grid_segments(cfg.label_grid, cfg.grid_cell)
                node = g.add_mission(st.t, st.pose, f.T_world_cam, f.K, seg, torch.zeros(int(seg.max()) + 1, 4))
                frames[id(node)] = f
            st = sim.step(0.6, 0.15 * np.sin(tick / 30.0), 0.1)
    finally:
        sim.close()
    return g, frames, np.array(path), cfg


def test_projected_footprints_lie_on_the_ground_driven_over(drive):
    g, frames, path, cfg = drive
    labelled = [n for n in g.nodes if np.isfinite(n.mask).any()]
    assert len(labelled) >= 10 and g.projections > 100
    total = inside = 0
    for n in labelled:
        pts = world_points(frames[id(n)], n.mask.shape)[np.isfinite(n.mask)]
        later = path[np.searchsorted(np.cumsum(np.r_[0, np.hypot(*np.diff(path, axis=0).T)]), n.s):]
        d = dist_to_path(pts[:, :2], later)
        total += len(d)
        inside += int((d <= cfg.footprint_width / 2 + 0.1).sum())
        assert np.abs(pts[:, 2]).max() < 0.05               # on the ground, not on anything raised
    assert inside / total > 0.97, inside / total
    # the label is the footprint's, min-merged; the segments under it are labelled
    n = labelled[0]
    assert np.nanmax(n.mask) == pytest.approx(0.7) and (n.labels > 0).any()
    assert all(n.valid for n in g.valid_nodes()) and len(g.valid_nodes()) == len([n for n in g.nodes if n.valid])


def test_a_footprint_behind_the_camera_labels_nothing():
    K = scale_intrinsics(np.array([[300.0, 0, 211.5], [0, 300.0, 119.5], [0, 0, 1]]), (240, 424), (60, 106))
    T = np.eye(4)
    T[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]])   # camera looking along world +x
    T[2, 3] = 0.5
    ahead = footprint_polygon((2.0, 0.0, 0.0), (2.1, 0.0, 0.0), 0.3)
    behind = footprint_polygon((-2.0, 0.0, 0.0), (-2.1, 0.0, 0.0), 0.3)
    assert project_polygon(ahead, K, T, (60, 106)).sum() > 0
    assert project_polygon(behind, K, T, (60, 106)).sum() == 0


def test_old_nodes_freeze_and_keep_their_labels(drive):
    g, *_ = drive
    node = next(n for n in g.nodes if n.valid)
    labels = node.labels.copy()
    g.freeze(node.t + g.config.freeze_after_s + 1.0)
    assert node.mask is None and np.array_equal(node.labels, labels) and node.valid


def test_a_node_freezes_only_once_older_than_freeze_after_s():
    """The 30 s memory rule (docs/ARCHITECTURE.md, "WVN"): at exactly freeze_after_s a node keeps its
    mask, just after it drops it; new_chain freezes every node at once."""
    g = WvnGraph(WvnConfig(segmentation="grid"), (240, 424))
    K = np.array([[300.0, 0, 211.5], [0, 300.0, 119.5], [0, 0, 1]])
    seg = grid_segments(g.config.label_grid, g.config.grid_cell)
    a = g.add_mission(10.0, (0.0, 0.0, 0.0), np.eye(4), K, seg, torch.zeros(int(seg.max()) + 1, 4))
    b = g.add_mission(20.0, (1.0, 0.0, 0.0), np.eye(4), K, seg, torch.zeros(int(seg.max()) + 1, 4))
    assert a.mask is not None
    g.freeze(10.0 + g.config.freeze_after_s)
    assert a.mask is not None and b.mask is not None
    g.freeze(10.0 + g.config.freeze_after_s + 1e-6)
    assert a.mask is None and b.mask is not None
    g.new_chain()
    assert b.mask is None and g.s == 0.0


def test_a_supervision_node_needs_the_spacing_and_keeps_the_lower_label():
    g = WvnGraph(WvnConfig(segmentation="grid"), (240, 424))
    assert g.add_supervision(0.0, (0.0, 0.0, 0.0), 0.9)
    assert not g.add_supervision(0.1, (0.05, 0.0, 0.0), 0.4)             # 5 cm < 10 cm: merged, min label
    assert not g.add_supervision(0.2, (0.08, 0.0, 0.0), 0.6)
    assert g._last_sup[1] == 0.4 and g.supervision_nodes == 1
    assert g.add_supervision(0.3, (0.1, 0.0, 0.0), 0.8) and g.supervision_nodes == 2
    g.move(0.0, (0.0, 0.0, 0.0))
    g.move(1.0, (3.0, 4.0, 0.0))
    assert g.s == pytest.approx(5.0)                                      # the odometer
