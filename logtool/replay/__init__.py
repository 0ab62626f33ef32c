"""Offline replay: the controllers in closed loop on the identified model (``docs/replay.md``).

:mod:`.loop` (the sample loop, plant switching, noise, divergence),
:mod:`.scenarios` (drop-off, pick-and-place, step, ramp, sine; the load
mapping), :mod:`.run` (model files -> result records), :mod:`.flight`
(indices of real flights at their load releases), :mod:`.batch` (the
``logtool evaluate`` batch and its results file).
"""

from .loop import LoopResult, run_loop
from .run import ReplayModels, load_replay_models, replay
from .scenarios import SCENARIOS, ReplayConfig

__all__ = ["LoopResult", "run_loop", "ReplayModels", "load_replay_models", "replay", "SCENARIOS", "ReplayConfig"]
