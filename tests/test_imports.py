"""``import jisph`` loads jax-md's neighbour lists only, and leaves the rest of jax-md usable."""

import subprocess
import sys

PROBE = """
import sys
import jisph
loaded = sorted(m for m in sys.modules if m.startswith("jax_md"))
assert "jax_md.partition" in loaded and "jax_md.rigid_body" not in loaded, loaded
assert "e3nn_jax" not in sys.modules
import jax_md
from jax_md import simulate
assert jax_md.energy.__name__ == "jax_md.energy" and simulate.__name__ == "jax_md.simulate"
assert jax_md.partition is jisph.neighbours.partition
try:
    jax_md.no_such_thing
except AttributeError as exc:
    assert "no_such_thing" in str(exc)
else:
    raise AssertionError("a missing attribute was not an AttributeError")
print("ok")
"""

BEFORE = """
import jax_md
import jisph
assert jisph.neighbours.partition is jax_md.partition and hasattr(jax_md, "rigid_body")
print("ok")
"""


def _run(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.strip()


def test_import_loads_only_the_neighbour_lists_and_the_rest_on_demand():
    assert _run(PROBE) == "ok"


def test_a_jax_md_imported_first_is_used_as_it_is():
    assert _run(BEFORE) == "ok"
