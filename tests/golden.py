"""Reference states for the refactoring guard: one small scene of each kind, a few steps.

``python tests/golden.py`` rewrites tests/data/golden.npz. Do that only for a deliberate change
of the numerics (and say so in the commit); tests/test_golden.py compares against it.
"""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from jisph.driver import Simulation  # noqa: E402
from jisph.model import get_model  # noqa: E402
from jisph.scenes import build_scene  # noqa: E402

PATH = Path(__file__).parent / "data" / "golden.npz"
N_STEPS = 6

#: (label, scene, model, scene options): every kind of scene, every model
CASES = (
    ("hydrostatic", "hydrostatic", "MODEL1", dict(width=0.2, depth=0.1, dx=0.01)),
    ("tank_case4", "oscillating-gravity", "MODEL4", dict(case="CASE4", dx=0.01, width=0.3)),
    ("tank_case1", "oscillating-gravity", "MODEL2", dict(case="CASE1", dx=0.01, width=0.3)),
    ("patch", "square-patch", "MODEL4", dict(l_over_dx=20)),
    ("cylinder", "floating-cylinder", "MODEL3", dict(dx=0.0762 / 4, width=0.8, depth=0.25)),
    ("dam_break", "dam-break", "MODEL1", dict(dx=0.146 / 10)),
)


def run_case(scene: str, model: str, options: dict, n_steps: int = N_STEPS) -> dict:
    """The state after n_steps steps, as flat NumPy arrays."""
    m = get_model(model)
    sim = Simulation(build_scene(scene, m, **options), m)
    step = jax.jit(sim.make_step(None))
    st, nb = sim.initial_state(), sim.nbrs
    for _ in range(n_steps):
        st, nb, _, _ = step(st, nb, m)
    p = st.particles
    out = {"r": p.r, "u": p.u, "p": p.p, "t": st.t}
    if st.body is not None:
        for k, v in st.body._asdict().items():
            out[f"body_{k}"] = v
    return {k: np.asarray(v) for k, v in out.items()}


def main() -> None:
    data = {}
    for label, scene, model, options in CASES:
        for k, v in run_case(scene, model, options).items():
            data[f"{label}/{k}"] = v
        print(label, "done", flush=True)
    PATH.parent.mkdir(exist_ok=True)
    np.savez_compressed(PATH, **data)
    print("wrote", PATH)


if __name__ == "__main__":
    main()
