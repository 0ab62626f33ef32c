"""System identification: ARX221, FOPTD, RLS, validation and the model file.

Modules, from the bottom up (none imports one above it; the order of the
imports below does not matter): ``offsets`` (per-segment constants), ``arx``,
``zoh``, ``foptd``, ``rls``, ``validation``, ``verdict``; ``data``
(identification data from read logs), ``model`` (the model file's
sections); ``release`` (the load-release sections), ``pipeline``
(``identify`` and ``identify_logs`` on read logs).  Reading logs and writing
model files for the commands is :mod:`logtool.workflows.identify`'s.

Public entry points: :class:`ArxModel`, :func:`fit_arx`,
:func:`refine_output_error`, :class:`RecursiveLeastSquares`, :func:`rls_arx`,
:class:`Foptd`, :func:`two_point`, :func:`fit_foptd`, :func:`foptd_from_arx`,
:func:`dmc_tuning`, :func:`fit_percent`, :func:`residual_analysis`,
:func:`static_baseline`, :func:`identify`, :func:`identify_logs`.  sysid
does no file I/O: model files are read and written by
:func:`logtool.workflows.identify.load_model` / ``write_model``.
"""

from .arx import SEED_PLANT, ArxFit, ArxModel, RefineResult, arx, fit_arx, refine_output_error
from .foptd import DmcTuning, Foptd, dmc_tuning, fit_foptd, foptd_from_arx, two_point
from .rls import RecursiveLeastSquares, RlsResult, rls_arx
from .model import IdentifiedModel
from .pipeline import identify, identify_logs
from .validation import ResidualAnalysis, StaticModel, fit_percent, residual_analysis, score, static_baseline

__all__ = [
    "ArxModel",
    "ArxFit",
    "SEED_PLANT",
    "arx",
    "fit_arx",
    "refine_output_error",
    "RefineResult",
    "RecursiveLeastSquares",
    "RlsResult",
    "rls_arx",
    "Foptd",
    "DmcTuning",
    "dmc_tuning",
    "two_point",
    "fit_foptd",
    "foptd_from_arx",
    "fit_percent",
    "residual_analysis",
    "ResidualAnalysis",
    "score",
    "static_baseline",
    "StaticModel",
    "IdentifiedModel",
    "identify",
    "identify_logs",
]
