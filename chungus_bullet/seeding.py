"""One seed, split into explicit, named generators (never global numpy or torch state).

    rngs = SeedTree(seed)
    rng = rngs.generator("worldgen/trees")   # np.random.Generator, same name -> same stream
    s = rngs.int_seed("head/init")           # plain int for torch.manual_seed / faiss

Names are hashed, so adding a new consumer never shifts the streams of the others.
"""
from __future__ import annotations

import hashlib

import numpy as np


def _name_key(name: str) -> list[int]:
    digest = hashlib.sha256(name.encode("utf-8")).digest()
    return [int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4)]


class SeedTree:
    def __init__(self, seed: int):
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)

    def sequence(self, name: str) -> np.random.SeedSequence:
        return np.random.SeedSequence([self.seed, *_name_key(name)])

    def generator(self, name: str) -> np.random.Generator:
        return np.random.default_rng(self.sequence(name))

    def int_seed(self, name: str) -> int:
        return int(self.sequence(name).generate_state(1, dtype=np.uint32)[0])

    def child(self, name: str) -> SeedTree:
        return SeedTree(self.int_seed(name))
