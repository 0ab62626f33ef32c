"""System identification: ARX221, FOPTD, RLS, validation and the model file.

The public entry points are re-exported here: :class:`ArxModel`,
:func:`fit_arx`, :class:`RecursiveLeastSquares`, :func:`rls_arx`.
"""

from .arx import SEED_PLANT, ArxFit, ArxModel, arx, fit_arx
from .rls import RecursiveLeastSquares, RlsResult, rls_arx

__all__ = [
    "ArxModel",
    "ArxFit",
    "SEED_PLANT",
    "arx",
    "fit_arx",
    "RecursiveLeastSquares",
    "RlsResult",
    "rls_arx",
]
