"""jax-md's neighbour lists, imported without the rest of jax-md.

``import jax_md`` imports every jax-md module: its energies pull in e3nn-jax and SciPy's signal
and statistics packages, and its rigid-body module computes at import. That was about 6 s of the
8–9 s ``import jisph`` took on a 2-core CPU, for every command, notebook kernel and test worker.
jisph uses only ``jax_md.partition`` and ``jax_md.space``. Where jax-md has not been imported
yet, this module registers the ``jax_md`` package without running its ``__init__`` and imports
those two submodules. The package runs its ``__init__`` (which imports the rest) the first time
anything else is asked of it, so ``import jax_md; jax_md.energy`` still works in the same
process, and a jax-md imported before jisph is used as it is.
"""

from __future__ import annotations

import importlib.util
import sys


def _register_lazy_package() -> None:
    spec = importlib.util.find_spec("jax_md")
    if spec is None or spec.loader is None or spec.submodule_search_locations is None:
        raise ImportError("jisph needs jax-md (pip install jax-md)")
    pkg = importlib.util.module_from_spec(spec)
    initialised = []

    def __getattr__(name: str):
        # a submodule is imported alone (``from jax_md import space`` inside partition);
        # anything else is the package's own: run its __init__ once
        if not name.startswith("__"):
            if importlib.util.find_spec(f"jax_md.{name}") is not None:
                return importlib.import_module(f"jax_md.{name}")
        if not initialised and (not name.startswith("__") or name == "__all__"):
            initialised.append(True)
            spec.loader.exec_module(pkg)
            if name in pkg.__dict__:
                return pkg.__dict__[name]
        raise AttributeError(f"module 'jax_md' has no attribute {name!r}")

    pkg.__getattr__ = __getattr__
    sys.modules["jax_md"] = pkg


if "jax_md" not in sys.modules:
    _register_lazy_package()
    try:
        import jax_md.partition
        import jax_md.space  # noqa: F401
    except BaseException:
        sys.modules.pop("jax_md", None)
        raise

from jax_md import partition, space  # noqa: E402

__all__ = ["partition", "space"]
