import numpy as np
import pytest

from chungus_bullet.seeding import SeedTree


def test_named_streams_are_reproducible_and_independent():
    a, b = SeedTree(7), SeedTree(7)
    assert np.array_equal(a.generator("x").random(5), b.generator("x").random(5))
    assert not np.array_equal(a.generator("x").random(5), a.generator("y").random(5))
    assert a.int_seed("z") == b.int_seed("z")
    assert SeedTree(8).int_seed("z") != a.int_seed("z")


def test_bad_seed_is_rejected():
    with pytest.raises(ValueError):
        SeedTree(-1)
