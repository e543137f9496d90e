import math

import numpy as np
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.nav.mppi import MPPI, MPPIConfig, WaypointFollower, cost_to_go, lookup, mppi_weights, rollout

RES = 0.1
ORIGIN = np.array([-10.0, -10.0])


def open_map(v=1.0):
    return np.full((200, 200), v, np.float32)


def cell(x, y):
    return int((y - ORIGIN[1]) / RES), int((x - ORIGIN[0]) / RES)


def test_rollout_unicycle_with_traction():
    m = open_map()
    r0, c0 = cell(0, 0)
    m[:, c0 + 10 :] = 0.5                                      # half traction beyond x = 1
    u = np.zeros((2, 20, 2))
    u[:, :, 0] = 1.0
    u[1, :, 1] = 0.5
    s, trav = rollout((0.0, 0.0, 0.0), u, m, ORIGIN, RES, dt=0.1)
    assert s.shape == (2, 21, 3) and trav.shape == (2, 21)
    # straight: 1 m at full speed, then 1 s at mu = 0.5 -> x = 1.5
    assert s[0, -1, 0] == pytest.approx(1.5, abs=0.11)
    assert s[0, -1, 1] == pytest.approx(0.0)
    assert s[1, -1, 2] == pytest.approx(1.0)                   # theta' = nu * w
    assert trav[0, 0] == 1.0 and trav[0, -1] == 0.5


def test_lookup_outside_and_weights():
    m = open_map()
    assert lookup(m, ORIGIN, RES, np.array([50.0]), np.array([0.0]), outside=0.0)[0] == 0.0
    w = mppi_weights(np.array([0.0, 1.0, 100.0]), 1.0)
    assert w.sum() == pytest.approx(1.0) and w[0] > w[1] > w[2]


def test_mppi_weights_at_the_default_temperature_by_hand():
    """w_k = exp(-(S_k - min S) / lambda) / sum (docs/ARCHITECTURE.md, "Navigation API"); at lambda = 0.3,
    costs 0.3 and 0.6 above the best weigh e^-1 and e^-2 of it."""
    assert MPPIConfig().temperature == 0.3
    w = mppi_weights(np.array([2.6, 2.0, 2.3, 5.0]), 0.3)
    z = np.array([math.exp(-2), 1.0, math.exp(-1), math.exp(-10)])
    assert np.allclose(w, z / z.sum(), rtol=1e-12, atol=0)
    assert w[1] == pytest.approx(0.665221, abs=1e-6)
    w = mppi_weights(np.array([0.0, 1.0]), 2.0)                     # a hotter temperature: flatter
    assert w[1] / w[0] == pytest.approx(math.exp(-0.5), rel=1e-12)


def test_cost_to_go_goes_around_a_wall():
    m = open_map()
    r, c = cell(0, 0)
    m[r - 50 : r + 50, c : c + 3] = 0.0                        # wall x in [0, 0.3], y in [-5, 5]
    cfg = MPPIConfig()
    field, org, res = cost_to_go(m, ORIGIN, RES, (2.0, 0.0), cfg)
    f = lambda x, y: field[int((y - org[1]) / res), int((x - org[0]) / res)]
    assert f(2.0, 0.0) < 0.3
    assert f(-1.0, 0.0) > 10.0                                 # around the 10 m wall, not 3 m
    assert f(-1.0, 6.0) < f(-1.0, 0.0)


def drive(ctrl, m, start, goal, steps=120, tol=0.4):
    state = np.array(start, float)
    path = [state.copy()]
    for _ in range(steps):
        v, w = ctrl.solve(state, goal, m, ORIGIN, RES)
        mu = max(lookup(m, ORIGIN, RES, np.array([state[0]]), np.array([state[1]]))[0], 0.0)
        state = state + np.array([mu * v * np.cos(state[2]) * 0.1, mu * v * np.sin(state[2]) * 0.1, w * 0.1])
        path.append(state.copy())
        if np.hypot(*(state[:2] - goal)) < tol:
            break
    return np.array(path)


def test_mppi_reaches_goal_in_open_map():
    ctrl = MPPI(MPPIConfig(seed=1))
    path = drive(ctrl, open_map(), (0, 0, 0), np.array([4.0, 2.0]))
    assert np.hypot(*(path[-1, :2] - [4.0, 2.0])) < 0.4


def test_mppi_avoids_obstacle_and_low_traversability():
    m = open_map()
    r, c = cell(2.0, 0.0)
    m[r - 8 : r + 8, c - 5 : c + 5] = 0.0                      # block on the straight line
    ctrl = MPPI(MPPIConfig(seed=2))
    goal = np.array([5.0, 0.0])
    path = drive(ctrl, m, (0, 0, 0), goal, steps=200)
    tr = lookup(m, ORIGIN, RES, path[:, 0], path[:, 1])
    assert tr.min() > 0.0                                      # never entered the block
    assert np.hypot(*(path[-1, :2] - goal)) < 0.4


def test_mppi_deterministic_with_seed():
    a = MPPI(MPPIConfig(seed=3)).solve((0, 0, 0), (3, 1), open_map(), ORIGIN, RES)
    b = MPPI(MPPIConfig(seed=3)).solve((0, 0, 0), (3, 1), open_map(), ORIGIN, RES)
    assert a == b


def test_the_euclidean_guide_steers_toward_a_goal_on_the_left():
    """Solve time is benchmarks/bench_mppi.py's; here the command: forward and turning left (+w) toward
    a goal at (3, 1) from the origin facing +x, and to the right for its mirror image."""
    m = open_map()
    left = MPPI(MPPIConfig(guide="euclidean", seed=0))
    right = MPPI(MPPIConfig(guide="euclidean", seed=0))
    for _ in range(3):
        vl, wl = left.solve((0, 0, 0), (3, 1), m, ORIGIN, RES)
        vr, wr = right.solve((0, 0, 0), (3, -1), m, ORIGIN, RES)
    assert vl > 0.3 and vr > 0.3
    assert wl > 0.05 and wr < -0.05


def test_waypoint_follower_and_config_checks():
    wf = WaypointFollower(np.array([[1.0, 0.0], [2.0, 0.0]]), tolerance=0.5)
    assert not wf.update((0.0, 0.0), 0.0)
    assert not wf.update((0.8, 0.0), 1.0) and wf.index == 1
    assert wf.update((2.2, 0.0), 2.0) and wf.reached_at == [1.0, 2.0]
    with pytest.raises(UserError):
        MPPIConfig(num_samples=1)
    with pytest.raises(UserError):
        MPPIConfig(guide="astar")
    with pytest.raises(UserError):
        WaypointFollower(np.zeros((0, 2)))


def test_reversing_costs_more_than_driving_forward():
    from chungus_bullet.nav.mppi import control_costs
    cfg = MPPIConfig()
    u = np.zeros((2, 10, 2))
    u[0, :, 0] = 0.3
    u[1, :, 0] = -0.3
    fwd, back = control_costs(u, cfg)
    assert back > fwd > 0
    assert control_costs(u, MPPIConfig(v_min=0.0))[1] == pytest.approx(fwd)   # no reverse: effort only
    with pytest.raises(UserError):
        MPPIConfig(v_min=0.5, v_max=0.4)


def test_mppi_backs_out_of_a_dead_end_and_flags_a_blocked_plan():
    """Inside a wall's footprint margin (a lethal cell of the eroded map) with the goal behind:
    the plan reverses out; on free ground it never reverses (it cannot see behind); on an
    all-lethal map the best plan is flagged blocked."""
    m = open_map()
    r, c = cell(0.0, 0.0)
    m[:, c:] = 0.0                                             # margin of a wall ahead covers the robot
    ctrl = MPPI(MPPIConfig(seed=4))
    vs = [ctrl.solve((0.05, 0.0, 0.0), (-3.0, 0.0), m, ORIGIN, RES)[0] for _ in range(5)]
    assert min(vs) < 0.0                                       # backs out of the margin
    ctrl = MPPI(MPPIConfig(seed=4))
    vs = [ctrl.solve((0.0, 0.0, 0.0), (-3.0, 0.0), open_map(), ORIGIN, RES)[0] for _ in range(10)]
    assert min(vs) >= 0.0                                      # turns instead of reversing blind
    assert not ctrl.info.blocked
    ctrl = MPPI(MPPIConfig(seed=4))
    ctrl.solve((0.0, 0.0, 0.0), (3.0, 0.0), open_map(0.05), ORIGIN, RES)
    assert ctrl.info.blocked and ctrl.info.lethal_ahead >= ctrl.config.block_lethal
    ctrl.solve((0.0, 0.0, 0.0), (3.0, 0.0), open_map(), ORIGIN, RES)
    assert not ctrl.info.blocked and ctrl.info.lethal_ahead == 0


def test_cost_to_go_pooling_and_cached_graph_match_the_direct_construction():
    """cost_to_go pools with strided minima and reuses the grid graph's structure per shape; the
    field must be what the direct construction (reshape-min pooling, a fresh COO graph) gives."""
    import math

    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    from chungus_bullet.nav.mppi import MPPIConfig, clearance_band, cost_to_go, trav_risk

    rng = np.random.default_rng(5)
    for h, w, f in ((61, 83, 2), (40, 40, 1), (50, 71, 3)):
        trav = np.clip(rng.random((h, w)).astype(np.float32) * 1.2, 0, 1)
        cfg = MPPIConfig(guide_downsample=f)
        origin, res, goal = np.array([-2.0, -1.0]), 0.1, (1.5, 2.0)
        field, _, r = cost_to_go(trav, origin, res, goal, cfg)
        field2, _, _ = cost_to_go(trav[::-1].copy(), origin, res, goal, cfg)     # same shape, cache reused
        hc, wc = h // f, w // f
        for t, got in ((trav, field), (trav[::-1].copy(), field2)):
            coarse = t[: hc * f, : wc * f].reshape(hc, f, wc, f).min(axis=(1, 3))
            cell = np.where(coarse < cfg.lethal_threshold, cfg.lethal_cost,
                            1.0 + cfg.guide_trav_weight * (1.0 - coarse)
                            + cfg.guide_risk_cost * trav_risk(coarse, cfg)).astype(np.float64)
            band = clearance_band(t, res, cfg)[: hc * f, : wc * f].reshape(hc, f, wc, f).max(axis=(1, 3))
            cell = (cell + cfg.guide_clearance_cost * band).reshape(-1)
            idx = np.arange(hc * wc).reshape(hc, wc)
            rows, cols, data = [], [], []
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                a = idx[max(0, -dr): hc - max(0, dr), max(0, -dc): wc - max(0, dc)].reshape(-1)
                b = idx[max(0, dr): hc + min(0, dr) or None, max(0, dc): wc + min(0, dc) or None].reshape(-1)
                length = (res * f) * math.hypot(dr, dc)
                rows.append(a)
                cols.append(b)
                data.append(0.5 * (cell[a] + cell[b]) * length)
            g = coo_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(hc * wc, hc * wc)).tocsr()
            gc = int(np.clip(np.floor((goal[0] - origin[0]) / (res * f)), 0, wc - 1))
            gr = int(np.clip(np.floor((goal[1] - origin[1]) / (res * f)), 0, hc - 1))
            want = dijkstra(g, directed=False, indices=gr * wc + gc).reshape(hc, wc)
            rf = res * f
            centre = np.array([origin[0] + (gc + 0.5) * rf, origin[1] + (gr + 0.5) * rf])
            want = want + float(np.hypot(*(centre - np.asarray(goal))))
            fin = np.isfinite(want)
            want[~fin] = want[fin].max() + 1.0
            assert np.array_equal(got, want)
        assert r == res * f


def test_bilinear_by_hand_and_at_the_edges():
    """Cell centres at +0.5; clamped at the edges (a quadratic map: extrapolating past the last
    centre would not give its value back)."""
    from chungus_bullet.nav.mppi import bilinear
    g = np.arange(5.0)[None, :] ** 2 + 10.0 * np.arange(4.0)[:, None] ** 2    # g[r, c] = c^2 + 10 r^2
    o = np.array([0.0, 0.0])
    at = lambda x, y: float(bilinear(g, o, 1.0, np.array([x]), np.array([y]))[0])
    assert at(2.5, 1.5) == g[1, 2] == 14.0                          # a cell centre
    assert at(3.0, 1.5) == pytest.approx(0.5 * (4 + 9) + 10)       # half way between columns 2 and 3
    assert at(2.5, 2.25) == pytest.approx(4 + 10 * (0.25 * 1 + 0.75 * 4))   # 3/4 of the way, rows 1 -> 2
    assert at(4.5, 3.5) == g[3, 4] == 106.0 and at(9.0, 9.0) == 106.0       # the last centre, and past it
    assert at(-3.0, 0.5) == g[0, 0]
    one = np.full((1, 1), 0.7)
    assert float(bilinear(one, o, 1.0, np.array([3.0]), np.array([-2.0]))[0]) == pytest.approx(0.7)


def test_each_guide_setting_is_checked_alone():
    for bad in ({"guide_downsample": 0}, {"guide_period": 0}, {"zero_mean_fraction": 1.0},
                {"zero_mean_fraction": -0.1}):
        with pytest.raises(UserError):
            MPPIConfig(**bad)
    assert MPPIConfig(guide_downsample=1, guide_period=1, zero_mean_fraction=0.0).guide_period == 1
