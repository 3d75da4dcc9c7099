"""Refactoring guard: a few steps of one small scene of each kind reproduce the stored states
(tests/golden.py writes them) to round-off."""

import numpy as np
import pytest
from golden import CASES, PATH, run_case


@pytest.fixture(scope="module")
def golden():
    return np.load(PATH)


@pytest.mark.parametrize("label,scene,model,options", CASES, ids=[c[0] for c in CASES])
def test_state_matches_the_stored_one(golden, label, scene, model, options):
    got = run_case(scene, model, options)
    keys = sorted(k.split("/", 1)[1] for k in golden.files if k.startswith(label + "/"))
    assert sorted(got) == keys
    for k in keys:
        ref = golden[f"{label}/{k}"]
        scale = max(float(np.max(np.abs(ref))), 1e-30)
        err = float(np.max(np.abs(got[k] - ref))) if ref.size else 0.0
        assert err <= 1e-9 * scale, f"{label}: {k} differs by {err:.3e} (scale {scale:.3e})"
