"""The network's numpy inference: Table 1 pinned, the JSON model file, its validation."""

from __future__ import annotations

import json
import math
import re
import warnings

import numpy as np
import pytest

from sinsnav.errors import ModelError
from sinsnav.nn.model import ARCMIN, NNModel, load_model, paper_table1


def _table1():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_model("paper-table1")


@pytest.mark.parametrize(
    "x, expected, digits",
    [(-2.0, 8.908, 3), (-0.1, 0.4211, 4), (0.1, -0.1384, 4), (2.0, -5.256, 3)],
)
def test_table1_values(x, expected, digits):
    assert round(float(_table1().predict(x)), digits) == expected


def test_table1_through_origin_with_tanh_not_logistic():
    assert f"{float(_table1().predict(0.0)):.1e}" == "-4.8e-05"
    assert round(float(paper_table1("logistic").predict(0.0)), 2) == -3.76


def test_table1_is_a_demonstration_with_a_warning():
    with pytest.warns(UserWarning, match="demonstration.*units"):
        m = load_model("paper-table1")
    assert m.activation == "tanh" and m.n_hidden == 10
    assert (m.input_unit, m.output_unit) == ("unknown", "unknown")
    assert (m.in_offset, m.in_scale, m.out_offset, m.out_scale) == (0.0, 1.0, 0.0, 1.0)
    # bounded output, about -7.2 to 9.1 (NAV_NOTES)
    y = m.predict(np.linspace(-100, 100, 2001))
    assert -7.3 < y.min() < -7.2 and 9.1 < y.max() < 9.2
    # unknown units are applied in arc-minutes
    assert math.isclose(float(m.predict_rad(-2.0 * ARCMIN)), 8.908 * ARCMIN, rel_tol=1e-4)


def test_formula_and_scaling():
    m = NNModel(w1=[1.0, -2.0], b1=[0.1, 0.2], w2=[0.5, 0.25], b2=-0.1, in_offset=1.0,
                in_scale=2.0, out_offset=3.0, out_scale=4.0)  # fmt: skip
    x = np.array([[0.0, 1.0], [2.0, -3.0]])
    xs = (x - 1.0) / 2.0
    net = 0.5 * np.tanh(xs + 0.1) + 0.25 * np.tanh(-2.0 * xs + 0.2) - 0.1
    np.testing.assert_allclose(m.predict(x), 3.0 + 4.0 * net, rtol=1e-15)
    assert m.predict(x).shape == (2, 2)
    lg = NNModel(w1=[1.0], b1=[0.0], w2=[1.0], b2=0.0, activation="logistic")
    expected = [0.0, 0.5, 1 / (1 + math.exp(-2)), 1.0]
    np.testing.assert_allclose(lg.predict([-800.0, 0.0, 2.0, 800.0]), expected, rtol=1e-15)


def test_json_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(5)
    m = NNModel(w1=rng.normal(size=7), b1=rng.normal(size=7), w2=rng.normal(size=7),
                b2=float(rng.normal()), activation="logistic", in_offset=1e-3, in_scale=3e-4,
                out_offset=-2e-3, out_scale=7e-4, metadata={"name": "x", "val": 0.1})  # fmt: skip
    m2 = NNModel.from_json(m.to_json())
    assert m2.to_json() == m.to_json()
    for k in ("w1", "b1", "w2"):
        np.testing.assert_array_equal(getattr(m2, k), getattr(m, k))
    path = tmp_path / "m.json"
    m.save(path)
    m3 = load_model(path)
    x = rng.normal(size=50) * 1e-3
    np.testing.assert_array_equal(m3.predict(x), m.predict(x))
    d = json.loads(path.read_text())
    assert d["format"] == "sinsnav-nn" and d["n_hidden"] == 7
    assert list(tmp_path.iterdir()) == [path]  # no temporary left behind


def _good() -> dict:
    return json.loads(paper_table1().to_json())


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.pop("weights"), "missing key weights"),
        (lambda d: d["weights"].pop("b2"), "missing key weights.b2"),
        (lambda d: d["scaling"].pop("in_scale"), "missing key scaling.in_scale"),
        (lambda d: d["weights"]["w1"].pop(), "weights.w1 has 9 values, n_hidden is 10"),
        (lambda d: d.update(n_hidden=11), "weights.w1 has 10 values, n_hidden is 11"),
        (lambda d: d.update(activation="relu"), "unknown activation 'relu'"),
        (lambda d: d["weights"]["w2"].__setitem__(3, "x"), "weights.w2 must be a list of numbers"),
        (lambda d: d["scaling"].update(out_scale=0.0), "must be nonzero"),
        (lambda d: d["units"].update(input="deg"), "units.input is 'deg'"),
        (lambda d: d.update(format="pickle"), "not a sinsnav network model"),
        (lambda d: d.update(format_version=2), "format_version 2 is not supported"),
    ],
)
def test_invalid_model_files(tmp_path, edit, message):
    d = _good()
    edit(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ModelError, match=message) as info:
        load_model(path)
    assert str(path) in str(info.value)


def test_non_finite_and_not_json(tmp_path):
    path = tmp_path / "nan.json"
    path.write_text(_good_text().replace('"b2": 0.93935', '"b2": NaN'))
    with pytest.raises(ModelError, match=r"weights\.b2 is not finite"):
        load_model(path)
    path.write_text(_good_text().replace("-0.30639", "Infinity"))
    with pytest.raises(ModelError, match=r"weights\.w1 has a non-finite value"):
        load_model(path)
    path.write_text("\x80 not json")
    with pytest.raises(ModelError, match=re.escape(str(path))):
        load_model(path)
    path.write_text("[1, 2]")
    with pytest.raises(ModelError, match="must be a JSON object"):
        load_model(path)
    with pytest.raises(ModelError, match=r"no such model file.*paper-table1"):
        load_model(tmp_path / "missing.json")


def _good_text() -> str:
    return paper_table1().to_json()


def test_constructor_validates():
    with pytest.raises(ModelError, match="b1 has 2 values, w1 has 1"):
        NNModel(w1=[1.0], b1=[1.0, 2.0], w2=[1.0], b2=0.0)
    with pytest.raises(ModelError, match="non-finite"):
        NNModel(w1=[np.nan], b1=[1.0], w2=[1.0], b2=0.0)
