"""Scenes: each module builds only what its physics needs."""

from __future__ import annotations

from collections.abc import Callable

from jisph.scenes import (
    dam_break,
    floating_cylinder,
    hydrostatic,
    oscillating_gravity,
    square_patch,
)
from jisph.scenes.builder import Scene, SceneBuilder, constant_gravity, lattice

SCENES: dict[str, Callable[..., Scene]] = {
    "hydrostatic": hydrostatic.build,
    "oscillating-gravity": oscillating_gravity.build,
    "square-patch": square_patch.build,
    "floating-cylinder": floating_cylinder.build,
    "dam-break": dam_break.build,
}


def get_scene(name: str) -> Callable[..., Scene]:
    """The builder of a registered scene."""
    if name not in SCENES:
        raise ValueError(f"scene = {name!r} is not one of {', '.join(SCENES)}")
    return SCENES[name]


def build_scene(name: str, model=None, **options) -> Scene:
    """Build a registered scene; options that are None are left at the scene's default, and an
    option the scene does not take is an error naming it (used by the CLI subcommands).

    With ``model`` (a :class:`jisph.Model`) the scene is made for it: its h_over_dx, and its
    C_u where the scene's default time step uses one; an explicit option wins."""
    import inspect

    build = get_scene(name)
    params = inspect.signature(build).parameters
    kwargs = {}
    if model is not None:
        kwargs["h_over_dx"] = model.h_over_dx
        if "courant" in params:
            kwargs["courant"] = model.courant
    for k, v in options.items():
        if v is None:
            continue
        if k not in params:
            raise ValueError(f"--{k.replace('_', '-')} does not apply to scene {name!r}")
        kwargs[k] = v
    return build(**kwargs)


__all__ = [
    "build_scene", "SCENES", "Scene", "SceneBuilder", "constant_gravity", "get_scene", "lattice"]
