"""Offline replay: the controllers in closed loop on the identified model (``docs/replay.md``).

:mod:`.loop` (the sample loop, plant switching, noise, divergence),
:mod:`.scenarios` (drop-off, pick-and-place, step, ramp, sine; the load
mapping), :mod:`.run` (model documents -> result records), :mod:`.flight`
(indices of real flights at their load releases), :mod:`.batch` (the
``logtool evaluate`` batch's settings, records and table).  No module here
reads or writes a file: :mod:`logtool.workflows` does.
"""

from .loop import LoopResult, run_loop
from .run import ReplayModels, replay, replay_models
from .scenarios import SCENARIOS, ReplayConfig

__all__ = ["LoopResult", "run_loop", "ReplayModels", "replay_models", "replay", "SCENARIOS", "ReplayConfig"]
