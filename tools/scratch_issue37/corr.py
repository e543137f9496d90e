"""Collect correspondences between coarse cells of frames along routes (training worlds)."""
import sys, math, time
import numpy as np
sys.path.insert(0, "/work/main")
from chungus_bullet.perception.backbone import get_backbone, Backbone
from chungus_bullet.perception.feature_eval import route_poses
from chungus_bullet.sim.generate import generate_world
from chungus_bullet.sim.simulator import SimConfig, Simulator
from chungus_bullet.sim.sensors import pixels_to_world

N = 56
bb = get_backbone("embedded-geo")
kinds = ["forest", "warehouse", "lot", "dark_lot"]
seeds = [int(s) for s in sys.argv[1].split(",")]
frames_per = int(sys.argv[2])
out = sys.argv[3]

def cell_geometry(fr):
    H, W = fr.depth.shape
    v = ((np.arange(N) + 0.5) * H / N).astype(int)
    u = ((np.arange(N) + 0.5) * W / N).astype(int)
    vv, uu = np.meshgrid(v, u, indexing="ij")
    d = fr.depth[vv, uu]
    ok = ~fr.sky[vv, uu] & np.isfinite(d) & (d > 0) & (d < 15)
    P = pixels_to_world(fr.depth, fr.K, fr.T_world_cam, uu.ravel(), vv.ravel()).reshape(N, N, 3)
    return P, ok, d

def project(fr, P):
    T = np.linalg.inv(fr.T_world_cam)
    Pc = P.reshape(-1, 3) @ T[:3, :3].T + T[:3, 3]
    z = Pc[:, 2]
    u = fr.K[0, 0] * Pc[:, 0] / np.maximum(z, 1e-6) + fr.K[0, 2]
    v = fr.K[1, 1] * Pc[:, 1] / np.maximum(z, 1e-6) + fr.K[1, 2]
    H, W = fr.depth.shape
    inb = (z > 0.1) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    ui = np.clip(u.astype(int), 0, W - 1); vi = np.clip(v.astype(int), 0, H - 1)
    dz = fr.depth[vi, ui]
    vis = inb & (np.abs(dz - z) < 0.03 * z + 0.05) & ~fr.sky[vi, ui]
    r = np.minimum(vi * N // H, N - 1); c = np.minimum(ui * N // W, N - 1)
    return vis, r * N + c

feats, dists, A, B, FR = [], [], [], [], []
base = 0
t0 = time.time()
for kind in kinds:
    for s in seeds:
        spec = generate_world(kind, s)
        poses = route_poses(spec, frames_per)
        sim = Simulator(spec, SimConfig(), seed=s)
        sim.reset()
        frs = []
        for k, pose in enumerate(poses):
            fr = sim.camera_at(pose)
            ch = bb.channels(Backbone.prepare(fr.rgb))
            P, ok, d = cell_geometry(fr)
            feats.append(ch.reshape(ch.shape[0], -1).T.astype(np.float32)); dists.append(np.where(ok, d, np.nan).ravel())
            frs.append((fr, P, ok))
        sim.close()
        # pairs: frame i with frames i+1..i+6 (and back)
        n = len(frs)
        for i in range(n):
            for j in range(max(0, i - 6), min(n, i + 7)):
                if i == j: continue
                fa, Pa, oka = frs[i]; fb = frs[j][0]
                vis, cb = project(fb, Pa)
                m = vis & oka.ravel() & np.isfinite(frs[j][2].ravel()[cb])
                ia = np.flatnonzero(m)
                A.append(base + i * N * N + ia); B.append(base + j * N * N + cb[ia])
        base += n * N * N
        print(kind, s, n, "frames", sum(map(len, A)), "pairs", f"{time.time()-t0:.0f}s", flush=True)
np.savez(out, feats=np.concatenate(feats), dist=np.concatenate(dists).astype(np.float32),
         a=np.concatenate(A), b=np.concatenate(B), names=np.array(bb._channel_names()))
