"""Random training worlds: valid world files for the simulator, seeded, and varied."""

from __future__ import annotations

import yaml

from perception.segmentation.worldgen import TEXTURE_SEED_BASE, random_world_spec
from sim.world import WorldError, parse_world


def first_valid(seed: int):
    for attempt in range(30):
        text = yaml.safe_dump(random_world_spec(seed, attempt=attempt), sort_keys=False)
        try:
            return parse_world(text, f"random-{seed}.yaml")
        except WorldError:
            continue
    raise AssertionError(f"seed {seed}: no valid world in 30 draws")


def test_specs_are_seeded() -> None:
    assert random_world_spec(3) == random_world_spec(3)
    assert random_world_spec(3) != random_world_spec(4)
    assert random_world_spec(3) != random_world_spec(3, attempt=1)


def test_generated_worlds_validate_and_vary() -> None:
    worlds = [first_valid(seed) for seed in range(12)]
    assert all(w.seed >= TEXTURE_SEED_BASE for w in worlds)  # never a shipped world's textures
    assert len({len(w.columns) for w in worlds}) >= 3
    assert len({round(w.deck.soffit, 1) for w in worlds}) >= 6
    assert any(w.rails for w in worlds) and not all(w.rails for w in worlds)
    assert any(w.low_texture for w in worlds)
    assert any(w.clutter for w in worlds)
    for w in worlds:
        for col in w.columns:
            assert col.height == w.deck.soffit
