"""jisph: a differentiable, jit-compiled incompressible SPH solver (CISPH-HS-HL-ECS + GC/DS)."""

from jisph._threads import limit_blas_threads

limit_blas_threads()  # before any step runs: see jisph._threads

import jisph._jax_md  # noqa: E402, F401  (jax-md's neighbour lists without the rest of it)
from jisph._version import __version__  # noqa: E402
from jisph.driver import RunResult, Simulation, SimulationError, WallCrossingError  # noqa: E402
from jisph.model import MODEL1, MODEL2, MODEL3, MODEL4, PRESETS, Model, get_model  # noqa: E402
from jisph.scenes import SCENES, Scene, SceneBuilder, get_scene  # noqa: E402
from jisph.state import Kind, Particles, SimState  # noqa: E402

__all__ = [
    "MODEL1", "MODEL2", "MODEL3", "MODEL4", "PRESETS", "Kind", "Model", "Particles",
    "RunResult", "SCENES", "Scene", "SceneBuilder", "SimState", "Simulation", "SimulationError",
    "WallCrossingError",
    "__version__", "get_model", "get_scene",
]
