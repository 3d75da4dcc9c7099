"""Scene → Scene: a copy of a built scene moved rigidly, with more probes (for losses over a
pressure field, docs/method.md §10), or with some of its physics changed."""

from __future__ import annotations

import dataclasses

import numpy as np

from jisph.physics import Probe
from jisph.scenes.builder import Scene

__all__ = ["translate_scene", "with_particle_probes", "with_physics", "with_preconditioner"]


def with_physics(scene: Scene, **fields) -> Scene:
    """A copy of ``scene`` with these fields of its :class:`~jisph.physics.Physics` replaced
    (validated as at construction), e.g. ``with_physics(scene, cg_preconditioner="jacobi")``."""
    return dataclasses.replace(scene, physics=dataclasses.replace(scene.physics, **fields))


def with_preconditioner(scene: Scene, preconditioner: str | None) -> Scene:
    """``scene`` with its PPE preconditioner set (``Physics.cg_preconditioner``); None keeps
    the scene's own."""
    if preconditioner is None:
        return scene
    return with_physics(scene, cg_preconditioner=preconditioner)


def translate_scene(scene: Scene, offset: tuple[float, float]) -> Scene:
    """The same scene moved rigidly by ``offset`` [m] (positions, domain and point probes).

    The physics is translation invariant (gravity is uniform), so the probe histories agree
    to round-off (tests/test_grad.py).
    """
    off = np.asarray(offset, dtype=np.float64).reshape(2)
    probes = tuple(
        p if p.point is None else p._replace(point=tuple(float(v) for v in np.add(p.point, off)))
        for p in scene.probes
    )
    return dataclasses.replace(
        scene,
        r=scene.r + off,
        lower=tuple(float(v) for v in np.add(scene.lower, off)),
        upper=tuple(float(v) for v in np.add(scene.upper, off)),
        probes=probes,
        config={**scene.config, "translated_by": [float(v) for v in off]},
    )


def with_particle_probes(scene: Scene, indices, prefix: str = "p") -> tuple[Scene, tuple]:
    """The scene with a particle probe ``f"{prefix}{i}"`` added for every index i.

    Returns (scene, names). A loss over many probes (a pressure field rather than one
    point) averages out the pair-by-pair switching of DS and makes the loss in α_ds far
    smoother; see tests/test_calibrate.py.
    """
    idx = [int(i) for i in np.asarray(indices).ravel()]
    new = tuple(Probe(name=f"{prefix}{i}", index=i) for i in idx)
    names = tuple(p.name for p in new)
    clash = set(names) & {p.name for p in scene.probes}
    if clash:
        raise ValueError(f"probe names {sorted(clash)} already exist")
    return dataclasses.replace(scene, probes=scene.probes + new), names
