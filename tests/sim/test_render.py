"""Renderers (EGL, TinyRenderer, auto fallback) and the lighting passes (sky, night)."""
from __future__ import annotations

import logging

import numpy as np
import pybullet as p
import pytest

from chungus_bullet.errors import UserError
from chungus_bullet.sim import render
from chungus_bullet.sim.render import Lighting, Renderer
from chungus_bullet.sim.simulator import SimConfig, Simulator

from .test_simulator import NIGHT, small_spec

OBJECTS = [
    {"class": "box", "mesh": "box", "pose": [3.0, 0.3, 0.0, 0.3]},
    {"class": "tree", "mesh": "tree", "pose": [7.0, -2.0, 0.0, 0.0]},
]
ZONES = [{"class": "mud", "shape": "circle", "center": [2.5, -1.0], "radius": 0.8}]


def _frame(renderer, lighting=None, seed=0, n=1):
    with Simulator(small_spec(OBJECTS, ZONES, lighting=lighting), SimConfig(renderer=renderer), seed=seed) as sim:
        sim.reset((0.0, 0.0, 0.0))
        frames = [sim.camera() for _ in range(n)]
        return sim.renderer.active, frames


@pytest.fixture(scope="module")
def both():
    egl_active, (egl,) = _frame("egl")
    tiny_active, (tiny,) = _frame("tiny")
    return egl_active, egl, tiny_active, tiny


def test_both_renderers_produce_images(both, tmp_path):
    egl_active, egl, tiny_active, tiny = both
    assert (egl_active, tiny_active) == ("egl", "tiny")
    for f in (egl, tiny):
        assert f.rgb.shape == (240, 424, 3)
        assert f.rgb.std() > 10                                  # not a flat colour
        assert (f.depth[~f.sky] < 80).all()
    # the two renderers see the same scene: same segmentation and depth almost everywhere
    assert (egl.segmentation == tiny.segmentation).mean() > 0.98
    both_ground = ~egl.sky & ~tiny.sky
    assert np.median(np.abs(egl.depth - tiny.depth)[both_ground]) < 0.01
    assert (egl.class_ids == tiny.class_ids).mean() > 0.98


def test_auto_falls_back_to_tiny_when_egl_is_refused(monkeypatch, caplog):
    def refuse(client):
        raise RuntimeError("EGL refused (test)")

    monkeypatch.setattr(render, "_load_egl_plugin", refuse)
    monkeypatch.setattr(render, "_fallback_logged", False)
    monkeypatch.setattr(render, "_egl_owner", None)
    client = p.connect(p.DIRECT)
    try:
        with caplog.at_level(logging.WARNING, logger="chungus_bullet.sim.render"):
            r1 = Renderer(client, "auto")
            r2 = Renderer(client, "auto")
        assert r1.active == r2.active == "tiny"
        fallback = [r for r in caplog.records if "falling back" in r.getMessage()]
        assert len(fallback) == 1                                # logged once
        with pytest.raises(UserError):
            Renderer(client, "egl")                              # explicit egl: a clear error
        rgb, zbuf, seg = r1.render(64, 48, p.computeViewMatrix([0, 0, 1], [1, 0, 1], [0, 0, 1]),
                                   p.computeProjectionMatrixFOV(60, 64 / 48, 0.1, 10))
        assert rgb.shape == (48, 64, 3) and zbuf.shape == seg.shape == (48, 64)
    finally:
        p.disconnect(physicsClientId=client)


def test_simulator_runs_on_the_fallback(monkeypatch):
    monkeypatch.setattr(render, "_load_egl_plugin", lambda client: (_ for _ in ()).throw(RuntimeError("no")))
    active, (f,) = _frame("auto")
    assert active == "tiny" and f.rgb.std() > 10


def test_unknown_renderer_is_a_user_error():
    client = p.connect(p.DIRECT)
    try:
        with pytest.raises(UserError):
            Renderer(client, "vulkan")
    finally:
        p.disconnect(physicsClientId=client)


def test_day_sky_is_painted_from_the_spec(both):
    _, egl, _, _ = both
    top = egl.rgb[0][egl.sky[0]].astype(float)
    assert len(top) and np.allclose(top.mean(0) / 255, [0.6, 0.75, 0.9], atol=0.12)


def test_night_is_dark_lit_by_the_flashlight_and_deterministic(both):
    _, day, _, _ = both
    _, (n1, n2) = _frame("tiny", lighting=NIGHT, seed=3, n=2)
    _, (m1,) = _frame("tiny", lighting=NIGHT, seed=3)
    _, (o1, _) = _frame("tiny", lighting=NIGHT, seed=4, n=2)
    assert np.array_equal(n1.rgb, m1.rgb)                        # same seed, same first frame
    assert not np.array_equal(n1.rgb, o1.rgb)                    # sensor noise depends on the seed
    assert not np.array_equal(n1.rgb, n2.rgb)                    # and changes frame to frame
    assert n1.rgb.mean() < 0.5 * day.rgb.mean()
    # the flashlight: the lit centre-bottom is far brighter than the image's top corners
    centre = n1.rgb[150:220, 160:260].mean()
    corner = n1.rgb[:40, :60].mean()
    assert centre > 3 * corner + 5
    # ground truth does not depend on the lighting
    assert np.array_equal(n1.class_ids, day.class_ids) or (n1.class_ids == day.class_ids).mean() > 0.98


def test_lighting_is_validated():
    with pytest.raises(UserError):
        Lighting.from_spec({"sun_direction": [1, 2]})
    with pytest.raises(UserError):
        Lighting.from_spec({"street_lights": [{"position": [1, 2]}]})
    lit = Lighting.from_spec({})
    assert not lit.night and lit.pybullet_light()["lightAmbientCoeff"] == 0.6


def test_one_egl_simulator_per_process():
    """The EGL plugin is process-wide: a second simulator falls back (auto) or refuses (egl)."""
    spec = small_spec(OBJECTS, ZONES)
    with Simulator(spec, SimConfig(renderer="egl")) as first:
        before = first.camera()
        with Simulator(spec, SimConfig(renderer="auto")) as second:
            assert second.renderer.active == "tiny"
            with pytest.raises(UserError):
                Simulator(spec, SimConfig(renderer="egl"))
            assert second.camera().rgb.std() > 10
            after = first.camera()
        assert np.array_equal(before.segmentation, after.segmentation)   # not disturbed
    with Simulator(spec, SimConfig(renderer="egl")) as again:          # released by close()
        assert again.renderer.active == "egl" and again.camera().rgb.std() > 10
