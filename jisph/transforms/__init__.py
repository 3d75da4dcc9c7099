"""Pure transforms a model composes into the step: GC (SPEC §7) and DS (SPEC §8)."""

from jisph.transforms.ds import dynamic_stabilizer
from jisph.transforms.gc import gc_gradient, gc_renormalisation

__all__ = ["dynamic_stabilizer", "gc_gradient", "gc_renormalisation"]
