"""Export to python-control, scipy and MATLAB (``ArxModel.to_control``/``to_scipy``, ``logtool export``).

Reference: the model's own step response (``ArxModel.step_response``, the
difference equation ``A(q) y = B(q) u(t - nk)`` run by ``scipy.signal.lfilter``)
and the exact-arithmetic fact that a unit step through ``q^-nk B / A`` is zero
for the first ``nk`` samples and ``b1`` at sample ``nk``.
"""

from __future__ import annotations

import json
import runpy
import warnings

import numpy as np
import pytest
from scipy import signal
from scipy.io import loadmat
from typer.testing import CliRunner

from logtool._jsonio import write_json
from logtool.cli import app
from logtool.cli.app import EXIT_ERROR, EXIT_USAGE
from logtool.sysid.arx import SEED_PLANT, ArxModel

control = pytest.importorskip("control", reason="python-control is the optional `control` extra")

runner = CliRunner()
N = 300


def _model(nk: int) -> ArxModel:
    # the seed's poles (eq. 2.54) with a two-tap B, so that b1 and the delay both matter
    return ArxModel(2, 2, nk, a=(-1.8, 0.81), b=(0.02, -0.01), ts_s=0.01, offset=0.05)


def _t(m: ArxModel) -> np.ndarray:
    return np.arange(N) * m.ts_s


@pytest.mark.parametrize("nk", [1, 2, 3])
def test_control_step_response_equals_logtools(nk):
    m = _model(nk)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning about leading zeros or anything else
        y = control.step_response(m.to_control(), T=_t(m)).outputs
    ref = m.step_response(N)
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-12, err_msg=f"nk = {nk}")
    # and the free-run simulation (ArxModel.simulate, at rest at u = 0 before a step at sample 5)
    sim = m.with_offset(0.0).simulate(np.r_[np.zeros(5), np.ones(N)])[5:]
    np.testing.assert_allclose(y, sim, rtol=0, atol=1e-12, err_msg=f"nk = {nk}")
    assert np.all(ref[:nk] == 0) and ref[nk] == pytest.approx(0.02, abs=1e-15)  # the delay is nk samples


@pytest.mark.parametrize("nk", [1, 2, 3])
def test_scipy_dstep_equals_logtools(nk):
    m = _model(nk)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # scipy's BadCoefficients would be raised here
        sys = m.to_scipy()
        _, (y,) = signal.dstep(sys, n=N)
    np.testing.assert_allclose(y.ravel(), m.step_response(N), rtol=0, atol=1e-12, err_msg=f"nk = {nk}")
    assert sys.dt == m.ts_s


@pytest.mark.parametrize("nk", [2, 3])
def test_the_obvious_control_tf_drops_delay_and_ours_does_not(nk):
    # the pitfall the export avoids: control.tf(b_poly, a_poly, ts) reads both as polynomials in z
    m = _model(nk)
    naive = control.step_response(control.tf(m.b_poly, m.a_poly, m.ts_s), T=_t(m)).outputs
    ref = m.step_response(N)
    assert not np.allclose(naive, ref, atol=1e-6)
    # it is the model nk - 1 samples early
    np.testing.assert_allclose(naive[: N - (nk - 1)], ref[nk - 1:], rtol=0, atol=1e-12)


def test_seed_plant_leading_zero_of_b_is_delay_not_a_warning():
    # SEED_PLANT: b = (0, 0.01), nk = 1: G(z) = 0.01 / (z^2 - 1.8 z + 0.81), eq. 2.54-2.55
    num, den = SEED_PLANT.transfer_function()
    np.testing.assert_array_equal(num, [0.01])
    np.testing.assert_array_equal(den, [1.0, -1.8, 0.81])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, (y,) = signal.dstep(SEED_PLANT.to_scipy(), n=N)
    np.testing.assert_allclose(y.ravel(), SEED_PLANT.step_response(N), rtol=0, atol=1e-12)


def test_offsets_are_attributes_and_names_are_the_signals():
    m = _model(2)
    sys = m.to_control(input_name="CTUN.DAlt", output_name="CTUN.Alt")
    assert sys.input_labels == ["CTUN_DAlt"] and sys.output_labels == ["CTUN_Alt"]  # python-control refuses "."
    assert sys.input_name == "CTUN.DAlt" and sys.output_name == "CTUN.Alt"
    # A(1) = 1 - 1.8 + 0.81 = 0.01: static offset = 0.05 / 0.01
    assert sys.offset == 0.05 and sys.static_offset == pytest.approx(5.0, rel=1e-12) and sys.nk == 2
    s = m.to_scipy()
    assert s.offset == 0.05 and s.ts_s == 0.01


# --------------------------------------------------------------------------- logtool export
def _model_file(tmp_path, nk: int = 2, rms: float | None = 0.02):
    m = _model(nk)
    arx = {**m.to_dict(), "stable": True}
    del arx["ts_s"]
    if rms is not None:
        arx["residual_rms"] = rms
    doc = {"ts_s": m.ts_s, "preferred": "arx", "arx": arx,
           "source": {"input": "CTUN.DAlt", "output": "CTUN.Alt", "logs": []},
           "validation_data": {"t_s": [0.0, 0.1, 0.2], "u": [1.0, 2.0, 3.0], "y_measured": [0, 0, 0],
                               "y_simulated": [0, 0, 0]}}
    return write_json(tmp_path / f"nk{nk}.model.json", doc, "logtool.model", 2), m


def _export(path, to, out, *more):
    return runner.invoke(app, ["export", str(path), "--to", to, "--out", str(out), *more])


@pytest.mark.parametrize("nk", [1, 2, 3])
def test_export_control_file_rebuilds_the_model(tmp_path, nk):
    path, m = _model_file(tmp_path, nk)
    out = tmp_path / "g.py"
    r = _export(path, "control", out)
    assert r.exit_code == 0, r.stderr
    assert f"delay {nk} sample(s)" in r.stdout and "static offset 5" in r.stdout and "u0 = 2" in r.stdout
    ns = runpy.run_path(str(out))
    y = control.step_response(ns["sys"], T=_t(m)).outputs
    np.testing.assert_allclose(y, m.step_response(N), rtol=0, atol=1e-12, err_msg=f"nk = {nk}")
    assert ns["DELAY_SAMPLES"] == nk and ns["OFFSET"] == 0.05 and ns["sys"].input_labels == ["CTUN_DAlt"] and ns["sys"].input_name == "CTUN.DAlt"
    # the operating point: mean validation command 2, y0 = dc_gain * 2 + static offset (dc gain 1 here)
    assert ns["OPERATING_POINT"]["u0"] == 2.0 and ns["OPERATING_POINT"]["y0"] == pytest.approx(7.0, rel=1e-12)


@pytest.mark.parametrize("nk", [1, 2, 3])
def test_export_scipy_file_rebuilds_the_model(tmp_path, nk):
    path, m = _model_file(tmp_path, nk)
    out = tmp_path / "g.py"
    assert _export(path, "scipy", out).exit_code == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ns = runpy.run_path(str(out))
        _, (y,) = signal.dstep(ns["sys"], n=N)
    np.testing.assert_allclose(y.ravel(), m.step_response(N), rtol=0, atol=1e-12, err_msg=f"nk = {nk}")


def test_export_mat_has_idpoly_fields(tmp_path):
    path, m = _model_file(tmp_path, nk=3)
    out = tmp_path / "g.mat"
    assert _export(path, "mat", out).exit_code == 0
    d = loadmat(out)
    np.testing.assert_array_equal(d["A"], [[1.0, -1.8, 0.81]])
    np.testing.assert_array_equal(d["B"], [[0.0, 0.0, 0.0, 0.02, -0.01]])  # idpoly: nk leading zeros
    for key in ("C", "D", "F"):
        np.testing.assert_array_equal(d[key], [[1.0]])
    assert d["Ts"].item() == 0.01 and d["NoiseVariance"].item() == pytest.approx(0.02 ** 2, rel=1e-12)
    assert d["InputName"].ravel()[0].item() == "CTUN.DAlt" and d["OutputName"].ravel()[0].item() == "CTUN.Alt"
    assert d["Offset"].item() == 0.05 and d["StaticOffset"].item() == pytest.approx(5.0, rel=1e-12)
    assert d["OperatingPoint"]["u0"].item().item() == 2.0


def test_export_mat_without_noise_variance_leaves_it_out(tmp_path):
    path, _ = _model_file(tmp_path, rms=None)
    assert _export(path, "mat", tmp_path / "g.mat").exit_code == 0
    assert "NoiseVariance" not in loadmat(tmp_path / "g.mat")


def test_export_json_and_json_flag(tmp_path):
    path, m = _model_file(tmp_path, nk=2)
    out = tmp_path / "g.json"
    r = _export(path, "json", out, "--json")
    assert r.exit_code == 0, r.stderr
    printed = json.loads(r.stdout)
    written = json.loads(out.read_text())
    assert written["schema"] == "logtool.export" and written["num"] == printed["num"] == [0.02, -0.01]
    assert written["den"] == [1.0, -1.8, 0.81, 0.0] and written["delay_samples"] == 2
    assert written["arx"]["b"] == [0.02, -0.01] and written["operating_point"]["u0"] == 2.0


def _one_error_line(r, code):
    lines = r.stderr.strip().splitlines()
    assert r.exit_code == code and len(lines) == 1 and lines[0].startswith("logtool: error: "), (r.exit_code, r.stderr)
    return lines[0]


def test_export_bad_input(tmp_path):
    path, _ = _model_file(tmp_path)
    assert "no such file" in _one_error_line(_export(tmp_path / "missing.json", "mat", tmp_path / "x.mat"),
                                             EXIT_ERROR)
    assert "'matlab': expected one of control, scipy, mat, json" in _one_error_line(
        _export(path, "matlab", tmp_path / "x.mat"), EXIT_USAGE)
    bad = tmp_path / "bad.model.json"
    bad.write_text("{not json")
    _one_error_line(_export(bad, "json", tmp_path / "x.json"), EXIT_ERROR)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"schema": "logtool.results", "schema_version": 1}))
    assert "logtool.model" in _one_error_line(_export(other, "json", tmp_path / "x.json"), EXIT_ERROR)
    assert "ending in .mat" in _one_error_line(_export(path, "mat", tmp_path / "x.json"), EXIT_ERROR)
    assert "'refined'" in _one_error_line(_export(path, "mat", tmp_path / "x.mat", "--section", "refined"),
                                          EXIT_ERROR)
    assert not (tmp_path / "x.mat").exists() and not (tmp_path / "x.json").exists()
    _one_error_line(runner.invoke(app, ["export", str(path), "--to", "mat"]), EXIT_USAGE)  # --out is required


def test_export_of_an_integrator_states_no_equilibrium(tmp_path):
    # A(1) = 0 (a pole at z = 1): no static offset or equilibrium; the files still read back
    doc = {"ts_s": 0.1, "preferred": "arx", "arx": {"na": 1, "nb": 1, "nk": 1, "a": [-1.0], "b": [0.1], "offset": 0.2},
           "source": {"input": "u", "output": "y", "logs": []}}
    path = write_json(tmp_path / "int.model.json", doc, "logtool.model", 2)
    for to, name in (("control", "g.py"), ("json", "g.json"), ("mat", "g.mat")):
        r = _export(path, to, tmp_path / name)
        assert r.exit_code == 0, r.stderr
    ns = runpy.run_path(str(tmp_path / "g.py"))
    assert ns["STATIC_OFFSET"] is None and ns["OPERATING_POINT"]["y0"] is None
    assert json.loads((tmp_path / "g.json").read_text())["static_offset"] is None
    # the step response of q^-1 0.1 / (1 - q^-1) is 0.1 k
    y = control.step_response(ns["sys"], T=np.arange(20) * 0.1).outputs
    np.testing.assert_allclose(y, 0.1 * np.arange(20), rtol=0, atol=1e-12)
