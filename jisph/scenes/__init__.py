"""Scenes: each module builds only what its physics needs."""

from __future__ import annotations

from collections.abc import Callable

from jisph.scenes import hydrostatic, oscillating_gravity, square_patch
from jisph.scenes.builder import Scene, SceneBuilder, constant_gravity, lattice

SCENES: dict[str, Callable[..., Scene]] = {
    "hydrostatic": hydrostatic.build,
    "oscillating-gravity": oscillating_gravity.build,
    "square-patch": square_patch.build,
}


def get_scene(name: str) -> Callable[..., Scene]:
    """The builder of a registered scene."""
    if name not in SCENES:
        raise ValueError(f"scene = {name!r} is not one of {', '.join(SCENES)}")
    return SCENES[name]


__all__ = ["SCENES", "Scene", "SceneBuilder", "constant_gravity", "get_scene", "lattice"]
