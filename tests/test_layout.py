"""The layers of LAYOUT.md: no module imports from a layer above its own."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LAYERS = {
    0: ["jisph._version", "jisph._threads", "jisph._jax_md", "jisph.kernel", "jisph.state",
        "jisph.physics", "jisph.neighbours"],
    1: ["jisph.model", "jisph.operators", "jisph.timecontrol", "jisph.energy"],
    2: ["jisph.ppe", "jisph.coarse", "jisph.projection", "jisph.rigid", "jisph.transforms"],
    3: ["jisph.stages", "jisph.assembly", "jisph.probes", "jisph.scenes"],
    4: ["jisph.step"],
    5: ["jisph.rollout"],
    6: ["jisph.driver", "jisph.results", "jisph.observers", "jisph.checkpoint", "jisph.io",
        "jisph.xdmf", "jisph.grad", "jisph.ensemble", "jisph.calibrate", "jisph.spectrum",
        "jisph.plotting", "jisph.manifest"],
    7: ["jisph", "jisph.cli", "jisph.reproduce"],
}


def layer_of(module: str) -> int:
    best, depth = None, -1
    for layer, prefixes in LAYERS.items():
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > depth:
                best, depth = layer, len(p)
    if best is None:
        raise KeyError(f"{module} is in no layer of LAYOUT.md")
    return best


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def runtime_imports(tree: ast.AST):
    """jisph imports outside ``if TYPE_CHECKING:`` blocks."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("jisph"):
            if node.module == "jisph":
                yield from (f"jisph.{a.name}" for a in node.names)
            else:
                yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name.startswith("jisph"))


MODULES = sorted((ROOT / "jisph").rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=[module_name(p) for p in MODULES])
def test_no_import_goes_up_a_layer(path):
    me = module_name(path)
    mine = layer_of(me)
    for dep in runtime_imports(ast.parse(path.read_text())):
        if dep == "jisph._version" or dep.startswith(me + "."):
            continue
        assert layer_of(dep) <= mine, f"{me} (layer {mine}) imports {dep} (layer {layer_of(dep)})"


def test_layout_md_names_every_layer():
    text = (ROOT / "LAYOUT.md").read_text()
    for prefixes in LAYERS.values():
        for p in prefixes:
            name = p.removeprefix("jisph.").removeprefix("jisph")
            if name:
                assert f"`{name}" in text, name
