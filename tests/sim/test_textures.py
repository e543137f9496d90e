import numpy as np
import pytest

from chungus_bullet.sim import textures as T


@pytest.mark.parametrize("name", T.MATERIALS)
def test_every_material_is_a_varied_rgb_image(name):
    img = T.material(name, 64, seed=3)
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8
    # not a flat colour: visible texture
    assert img.reshape(-1, 3).std(0).max() > 4.0, name


def test_materials_are_deterministic_and_seeded():
    a = T.material("gravel", 64, 1)
    b = T.material("gravel", 64, 1)
    c = T.material("gravel", 64, 2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    a[0, 0] = 0                      # a returned copy: the memoised image is untouched
    assert np.array_equal(T.material("gravel", 64, 1), b)


def test_materials_look_different_from_each_other():
    means = {n: T.material(n, 64, 0).reshape(-1, 3).mean(0) for n in T.GROUND}
    assert np.linalg.norm(means["asphalt"] - means["concrete"]) > 60
    assert np.linalg.norm(means["short_grass"] - means["dirt"]) > 40
    assert np.linalg.norm(means["water"] - means["mud"]) > 20
    assert means["short_grass"][1] > means["short_grass"][0]     # green
    assert means["water"][2] > means["water"][0]                 # bluish


@pytest.mark.parametrize("name", sorted(T.GROUND))
def test_ground_materials_tile_without_seams(name):
    img = T.material(name, 128, 0).astype(float)
    # the step across the wrap edge is no larger than typical steps inside the image
    inner = np.abs(np.diff(img, axis=1)).mean()
    seam = np.abs(img[:, 0] - img[:, -1]).mean()
    inner_v = np.abs(np.diff(img, axis=0)).mean()
    seam_v = np.abs(img[0] - img[-1]).mean()
    assert seam < 2.5 * inner + 2 and seam_v < 2.5 * inner_v + 2, (seam, inner, seam_v, inner_v)


def test_periodic_noise_is_normalised_and_periodic():
    rng = np.random.default_rng(0)
    n = T.periodic_noise((64, 64), rng, beta=2.0)
    assert abs(n.mean()) < 1e-6 and abs(n.std() - 1) < 1e-6
    step = np.abs(np.diff(n, axis=0)).mean()
    assert np.abs(n[0] - n[-1]).mean() < 3 * step


def test_car_paint_and_painted_metal_take_the_colour():
    red = T.car_paint((200, 30, 30), 32, 0).reshape(-1, 3).mean(0)
    assert red[0] > 2 * red[1]
    blue = T.painted_metal((30, 60, 200), 32, 0).reshape(-1, 3).mean(0)
    assert blue[2] > 2 * blue[0]


def test_unknown_material():
    with pytest.raises(KeyError):
        T.material("plutonium")


def test_water_has_a_dark_night_look_and_nothing_else_does():
    day, night = T.material("water", 64, 0), T.material("water", 64, 0, night=True)
    assert night.mean() < 0.5 * day.mean()                        # a mirror of the black sky
    assert np.array_equal(T.material("asphalt", 64, 0, night=True), T.material("asphalt", 64, 0))
    assert np.array_equal(T.material("water", 64, 0), day)        # the day look is memoised apart


def test_a_night_world_builds_its_ground_apart_from_the_same_layout_by_day():
    from chungus_bullet.sim.world import ground_key
    from chungus_bullet.sim.worldspec import spec_from_dict
    from tests.nav.worlds import corridor_world

    w = corridor_world()
    day = spec_from_dict(w, base_dir=".", source="day")
    w["lighting"] = dict(w["lighting"], night=True)
    night = spec_from_dict(w, base_dir=".", source="night")
    assert ground_key(day) != ground_key(night)
