"""The shared arithmetic (A(1), offsets, RLS, ARX steppers) against the numbers recorded before it moved.

``tests/golden/shared_arithmetic.npz`` was written by
``tests/golden/build_shared_arithmetic.py`` on the code before A(1), the offset
shifts, the RLS recursion and the per-sample ARX stepper had one home each;
the same computation now must give the same numbers.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

GOLDEN_DIR = Path(__file__).parent / "golden"


def _builder():
    spec = importlib.util.spec_from_file_location("build_shared_arithmetic",
                                                  GOLDEN_DIR / "build_shared_arithmetic.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def recomputed():
    return _builder().compute()


@pytest.fixture(scope="module")
def golden():
    with np.load(GOLDEN_DIR / "shared_arithmetic.npz") as z:
        return {k: z[k] for k in z.files}


def test_golden_has_every_entry(recomputed, golden):
    assert sorted(recomputed) == sorted(golden)


# rtol 1e-12: the refactor changed the order of a few floating-point operations
# (A(1) summed once, one RLS update), which moves results by a few ulps, far
# below any number logtool reports; atol covers entries that are exactly zero
# or cancel to ~1e-17 (offsets of detrended models, a zero b coefficient).
#
# Looser entries.  ``rls_*`` and ``log_rls_a1``: identification's recursion
# multiplied by ``1 / (lambda + phi' P phi)`` where ADMC's divided by it; the one
# implementation divides (ADMC's traces, ``loop_admc*``, stay within 1e-12).
# From ``P(0) = 1000 I`` the first updates cancel entries of size 1000 down to
# 1e-3, which turns that ulp into at most 1e-7 relative on the trajectories
# (9e-8 measured), six orders below the RLS's own scatter.
# ``loop_admc``, ``loop_admc-smooth`` and their ``indices_``: re-recorded (these four keys only) when
# the supervisor's ``set_scale`` began rebuilding the free response (the plant mechanism, issue 20);
# the builder runs them with ``mechanism="plant"``, the form they were recorded with.
# ``indices_*`` (entry 3) and ``log_flight_scores`` (entries 5 and 16): O_V alone re-recorded when it
# became the overshoot beyond the band (logtool.metrics, issue 20); every other entry unchanged.
# ``rls_theta_312`` and ``log_rls_a1``: re-recorded (these two keys only) when identification's RLS
# bounded the trace of P (``rls_arx(bounded=True)``, issue 18: in a quiet hover trace(P) reached 2e10).
# ``refine_keep_dc`` stops scipy's least_squares after 30
# evaluations, far from its optimum, where the finite-difference Jacobian turns
# an ulp of the residual into a different path (1.7e-5 relative after A(1) was
# summed as the model sums it).  The sample log's refined model, which
# converges, agrees at 1e-12.
LOOSER = {"refine_keep_dc": 1e-4, "rls_theta": 1e-6, "rls_errors": 1e-6, "rls_model_at": 1e-6,
          "rls_theta_312": 1e-6, "log_rls_a1": 1e-6}


@pytest.mark.parametrize("key", sorted(np.load(GOLDEN_DIR / "shared_arithmetic.npz").files))
def test_numbers_unchanged(recomputed, golden, key):
    np.testing.assert_allclose(recomputed[key], golden[key], rtol=LOOSER.get(key, 1e-12), atol=1e-14,
                               err_msg=f"{key}: differs from the golden file")
