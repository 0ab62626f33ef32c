"""The numbers of the shared arithmetic (ARX, A(1), RLS, steppers, offsets, controllers) on fixed inputs.

Run: ``.venv/bin/python tests/golden/build_shared_arithmetic.py`` writes
``tests/golden/shared_arithmetic.npz``; ``tests/test_shared_arithmetic.py``
recomputes every entry with :func:`compute` and compares.  Rebuild it only when
a change of the numbers is intended, and say why in the commit.

The inputs: seeded ARX data of the seed plant (three segments with different
levels), the seed plants at other sample times, one bundled sample log
(identification and flight scoring) and a short closed-loop run of each
model-based controller with a plant switch and an input step.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).with_name("shared_arithmetic.npz")
SAMPLE_LOG = ROOT / "sample_logs" / "admc_300g_s1.bin"


def _model_vec(m) -> np.ndarray:
    """``[a..., b..., offset, dc_gain, static_offset, ts_s]`` of an ArxModel (None: empty)."""
    if m is None:
        return np.zeros(0)
    return np.array(list(m.a) + list(m.b) + [m.offset, m.dc_gain, m.static_offset, m.ts_s], dtype=float)


def _seeded_data():
    from logtool.sysid.arx import SEED_PLANT, ArxModel

    rng = np.random.default_rng(20261218)
    plant = ArxModel(2, 2, 1, a=SEED_PLANT.a, b=(0.004, 0.006), ts_s=0.01, offset=0.03)
    segs = []
    for level in (1.0, 2.5, -0.5):
        u = level + np.cumsum(rng.normal(0.0, 0.05, 400))
        y = plant.simulate(u) + rng.normal(0.0, 0.002, u.size) + 0.1 * level
        segs.append((u, y))
    return plant, segs


def _arx_part(out: dict) -> None:
    from logtool.sysid import data as sdata
    from logtool.sysid.arx import SEED_PLANT, fit_arx, refine_output_error
    from logtool.sysid.offsets import estimated_offset
    from logtool.sysid.zoh import resample_arx

    plant, segs = _seeded_data()
    for constant in (True, False, "per-segment"):
        f = fit_arx(segs, None, na=2, nb=2, nk=1, ts_s=0.01, constant=constant)
        key = {True: "const", False: "noconst", "per-segment": "perseg"}[constant]
        out[f"fit_{key}"] = np.concatenate((_model_vec(f.model), [f.residual_rms, f.condition_number],
                                            np.asarray(f.segment_offsets, dtype=float)))
    f3 = fit_arx(segs, None, na=3, nb=2, nk=2, ts_s=0.01)
    out["fit_arx322"] = _model_vec(f3.model)
    for mode in ("segment", "constant", "common", "means", "none"):
        _, m = sdata.fit_with_offset(segs, 2, 2, 1, 0.01, mode)
        out[f"fit_with_offset_{mode}"] = _model_vec(m)
    out["restore_offset"] = _model_vec(sdata.restore_offset(plant, (0.7, -1.3)))
    out["estimated_offset"] = np.array([estimated_offset(plant, u, y, kind) for u, y in segs
                                        for kind in ("simulation", "prediction")])
    r = refine_output_error(fit_arx(segs, None, ts_s=0.01, constant="per-segment").model, segs,
                            offset="initial", keep_dc_gain=True, max_nfev=30)
    out["refine_keep_dc"] = _model_vec(r.model)
    out["resample_seed_0.02"] = _model_vec(resample_arx(SEED_PLANT, 0.02))
    out["resample_offset_0.05"] = _model_vec(resample_arx(plant, 0.05))
    out["simulate_free_run"] = plant.simulate(segs[0][0][:200])
    out["predict"] = plant.predict(segs[0][0][:200], segs[0][1][:200])


def _rls_part(out: dict) -> None:
    from logtool.sysid.rls import RecursiveLeastSquares, rls_arx

    _, segs = _seeded_data()
    u, y = segs[1]
    res = rls_arx(u, y, na=2, nb=2, nk=1, lam=0.98, rho=1000.0, ts_s=0.01, offset=2.5)
    out["rls_theta"] = res.theta
    out["rls_errors"] = res.errors
    out["rls_model_at"] = np.concatenate([_model_vec(res.model_at(i)) for i in (10, 200, res.theta.shape[0] - 1)])
    res3 = rls_arx(u, y, na=3, nb=1, nk=2, lam=0.95, rho=100.0, ts_s=0.01)
    out["rls_theta_312"] = res3.theta
    rng = np.random.default_rng(7)
    phis = rng.normal(size=(300, 5))
    ys = phis @ np.array([0.5, -0.2, 0.1, 0.05, 1.0]) + rng.normal(0.0, 0.01, 300)
    # the estimator object, and the same with ADMC's guards (trace bound, reset on NaN)
    for name, guards in (("rls_object", {}), ("rls_float", {"p_max": 1e3 * 500.0 * 5, "reset_non_finite": True})):
        est = RecursiveLeastSquares(5, lam=0.97, rho=500.0, **guards)
        eps = [est.update(list(p), float(t)) for p, t in zip(phis, ys)]
        out[name] = np.concatenate((est.theta, est.P.ravel(), eps))


def _plant_part(out: dict) -> None:
    from logtool.replay.plants import parameter_change, seed_plant
    from logtool.replay.run import ReplayModels, retrim, trimmed_plants

    plant, _ = _seeded_data()
    for name in ("seed-arx", "seed-foptd"):
        for ts in (0.01, 0.02):
            out[f"plant_{name}_{ts}"] = _model_vec(seed_plant(name, ts))
    out["parameter_change_drop"] = _model_vec(parameter_change(plant, 0.2, True))
    out["parameter_change_pick"] = _model_vec(parameter_change(plant, 0.1, False))
    out["retrim"] = _model_vec(retrim(plant, 3.0, 2.0))
    after = parameter_change(plant, 0.2, True)
    for keep in (True, False):
        tp = trimmed_plants(ReplayModels("g", None, plant, before=plant, after=after), 4.0, keep_jump=keep)
        out[f"trimmed_plants_{keep}"] = np.concatenate([_model_vec(tp[k]) for k in ("nominal", "before", "after")])


def _loop_part(out: dict) -> None:
    from logtool.control.admc import ADMC
    from logtool.control.registry import make_config
    from logtool.control.dmc import DMC
    from logtool.control.mrac import MRAC
    from logtool.metrics import compute_indices
    from logtool.replay.loop import run_loop
    from logtool.replay.plants import parameter_change, seed_plant

    plant = seed_plant("seed-arx", 0.01)
    after = parameter_change(plant, 0.2, True)
    n = 600
    rng = np.random.default_rng(3)
    noise = rng.normal(0.0, 0.02, n)
    r = np.full(n, 2.0)
    r[100:] += 0.5
    d = np.zeros(n)
    d[350:] = -0.3
    makers = {
        "dmc": lambda: DMC(0.01, plant, config=make_config("dmc")),
        "admc": lambda: ADMC(0.01, plant, config=make_config("admc", warmup_s=1.0, mechanism="plant")),
        "admc-full": lambda: ADMC(0.01, plant, config=make_config("admc", mode="full", warmup_s=1.0,
                                                                  update_every=20)),
        "admc-smooth": lambda: ADMC(0.01, plant, config=make_config("admc-smooth", warmup_s=1.0, mechanism="plant"),
                                    name="admc-smooth"),
        "mrac": lambda: MRAC(0.01, plant, config=make_config("mrac")),
    }
    for name, make in makers.items():
        c = make()
        res = run_loop(c, plant, r, 0.01, 2.0, disturbance_m=d, switches=[(300, after)], noise=noise)
        parts = [res.output_m, res.command_m]
        if hasattr(c, "k_trace"):
            parts += [np.asarray(c.k_trace), np.asarray(c.a1_trace), c.rls.theta]
        if name == "mrac":
            parts.append([c.theta])
        out[f"loop_{name}"] = np.concatenate(parts)
        ind = compute_indices(res.t_s, res.output_m, res.reference_m, t0_s=3.5)
        out[f"indices_{name}"] = np.array([v for v in ind.to_dict().values()
                                           if isinstance(v, (int, float)) and not isinstance(v, bool)], dtype=float)


def _sample_log_part(out: dict) -> None:
    from logtool.io import read_log
    from logtool.replay.flight import score_flight
    from logtool.sysid.pipeline import identify_logs

    log = read_log(SAMPLE_LOG)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        im = identify_logs([log])
    for key in ("arx", "refined", "before_release", "after_release", "release_disturbance"):
        out[f"log_{key}"] = _model_vec(getattr(im, key))
    rls = im.doc.get("rls") or {}
    out["log_rls_a1"] = np.asarray(rls.get("a1", []), dtype=float)
    _, records, _ = score_flight(log, SAMPLE_LOG.name, None)
    vals = []
    for rec in records:
        vals += [float(v) for v in rec.values() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    out["log_flight_scores"] = np.asarray(vals, dtype=float)


def compute() -> dict:
    """Every golden entry, name -> float array."""
    out: dict = {}
    for part in (_arx_part, _rls_part, _plant_part, _loop_part, _sample_log_part):
        part(out)
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def main() -> None:
    sys.path.insert(0, str(ROOT))
    out = compute()
    np.savez_compressed(GOLDEN, **out)
    print(f"{GOLDEN}: {len(out)} entries, {GOLDEN.stat().st_size / 1024:.0f} KB")


if __name__ == "__main__":
    main()
