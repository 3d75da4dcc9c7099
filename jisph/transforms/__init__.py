"""Pure transforms a model composes into the step: GC (docs/method.md §7) and DS (§8)."""

from jisph.transforms.ds import dynamic_stabilizer
from jisph.transforms.gc import gc_gradient, gc_renormalisation

__all__ = ["dynamic_stabilizer", "gc_gradient", "gc_renormalisation"]
