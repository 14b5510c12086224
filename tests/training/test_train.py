"""Training with torch: reproducible, accurate on a known function, round trip, numpy = torch."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("torch", reason="training needs torch (pip install 'sinsnav[nn]')")

from sinsnav.cli.main import main
from sinsnav.errors import ModelError
from sinsnav.nn.model import NNModel, load_model
from sinsnav.training.train import split_segments, torch_forward, train, train_from_files

ARCMIN = math.pi / 180 / 60


def _truth(x):
    """A smooth dphi_y -> dphi_z map in rad, nonlinear over +-20 arcmin."""
    return 3e-3 * np.tanh(x / (8 * ARCMIN)) - 0.4 * x + 2e-4


def _segments(n=6, samples=100, seed=0):
    """Segments like warm-ups: each sweeps dphi_y over most of +-15 arcmin (validation then
    interpolates, as it should)."""
    rng = np.random.default_rng(seed)
    xs, ys = [], []
    for _ in range(n):
        u = np.linspace(0.0, 1.0, samples)
        x = rng.uniform(12, 16) * ARCMIN * np.sin(2 * np.pi * u + rng.uniform(0, 2 * np.pi))
        xs.append(x)
        ys.append(_truth(x))
    return xs, ys


@pytest.fixture(scope="module")
def trained():
    xs, ys = _segments()
    return train(xs, ys, seed=3, max_epochs=30, created="2024-01-01T00:00:00+00:00"), (xs, ys)


def test_reproducible_bit_for_bit(trained):
    (m1, r1), (xs, ys) = trained
    m2, r2 = train(xs, ys, seed=3, max_epochs=30, created="2024-01-01T00:00:00+00:00")
    assert m1.to_json() == m2.to_json()
    assert r1 == r2
    m3, _ = train(xs, ys, seed=4, max_epochs=2, created="2024-01-01T00:00:00+00:00")
    assert m3.to_json() != m1.to_json()


def test_fits_a_smooth_function(trained):
    (m, r), (_xs, ys) = trained
    assert r.val_segments and not set(r.val_segments) & set(r.train_segments)
    y_range = np.ptp(np.concatenate(ys))
    assert r.val_rmse < 1e-3 * y_range
    x = np.linspace(-11, 11, 221) * ARCMIN  # inside every segment's range
    assert np.max(np.abs(m.predict(x) - _truth(x))) < 5e-3 * y_range
    v = m.metadata["validation"]
    assert v["val_rmse"] == r.val_rmse and v["val_segments"] == r.val_segments
    assert r.val_rel_error < 0.02  # the paper's Fig. 2 bound, comfortably


def test_scaling_stored_and_round_trip(trained, tmp_path):
    (m, _), (xs, _ys) = trained
    x_tr = np.concatenate([xs[i] for i in split_segments(6, 0.25, 3)[0]])
    assert m.in_offset == float(np.mean(x_tr)) and m.in_scale == float(np.std(x_tr))
    assert (m.input_unit, m.output_unit) == ("rad", "rad")
    path = tmp_path / "m.json"
    m.save(path)
    m2 = load_model(path)
    assert m2.to_json() == m.to_json()
    x = np.linspace(-20, 20, 101) * ARCMIN
    np.testing.assert_array_equal(m2.predict(x), m.predict(x))


@pytest.mark.parametrize("activation", ["tanh", "logistic"])
def test_numpy_inference_equals_torch(trained, activation):
    (m, _), _ = trained
    if activation == "logistic":
        m = NNModel(**{**m.__dict__, "activation": "logistic"})
    x = np.linspace(-30, 30, 201) * ARCMIN
    # the same formula in float64; tanh/sigmoid implementations may differ in the last bits
    np.testing.assert_allclose(m.predict(x), torch_forward(m, x), rtol=1e-13, atol=1e-18)


def test_split_by_whole_segments_from_the_seed():
    tr, va = split_segments(8, 0.25, seed=1)
    assert len(va) == 2 and sorted(tr + va) == list(range(8))
    assert split_segments(8, 0.25, seed=1) == (tr, va)
    assert split_segments(1, 0.25, seed=1) == ([0], [])
    assert split_segments(3, 0.0, seed=1) == ([0, 1, 2], [])


def test_errors():
    xs, ys = _segments(n=2, samples=10)
    with pytest.raises(ModelError, match="constant"):
        train([np.zeros(5), np.zeros(5)], [np.ones(5), np.ones(5)])
    with pytest.raises(ModelError, match="segment 1"):
        train(xs, [ys[0], ys[1][:-1]])
    with pytest.warns(UserWarning, match="one training segment"):
        _, r = train(xs[:1], ys[:1], max_epochs=3)
    assert r.val_rmse is None


def _write_csv(path, segments):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "dphi_y", "dphi_z", "segment", "note"])
        for label, (x, y) in segments.items():
            for i, (a, b) in enumerate(zip(x, y, strict=True)):
                w.writerow([f"{i * 0.1:.1f}", repr(float(a)), repr(float(b)), label, "x"])


def test_train_from_files_and_command(tmp_path):
    xs, ys = _segments(n=4, samples=60, seed=7)
    _write_csv(tmp_path / "a.csv", {"1": (xs[0], ys[0]), "2": (xs[1], ys[1])})
    _write_csv(tmp_path / "b.csv", {"7": (xs[2], ys[2]), "8": (xs[3], ys[3])})
    paths = [tmp_path / "a.csv", tmp_path / "b.csv"]
    m, r = train_from_files(paths, seed=0, created="c")
    assert r.n_segments == 4 and r.segment_names == ["a.csv#1", "a.csv#2", "b.csv#7", "b.csv#8"]
    hashes = [i["sha256"] for i in m.metadata["training_inputs"]]
    assert len(hashes) == 2 and all(len(h) == 64 for h in hashes)

    out = tmp_path / "model.json"
    res = CliRunner().invoke(main, ["train-nn", *map(str, paths), "-o", str(out), "--hidden",
                                    "6", "--seed", "0"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "validation RMSE" in res.output and "model written to" in res.output
    m2 = load_model(out)
    assert m2.n_hidden == 6 and json.loads(out.read_text())["metadata"]["training_inputs"]
    res = CliRunner().invoke(main, ["train-nn", str(tmp_path / "none.csv"), "-o", str(out)])
    assert res.exit_code == 1 and "sinsnav: error:" in res.output and "none.csv" in res.output
    (tmp_path / "bad.csv").write_text("time_s,dphi_y\n0,1\n")
    res = CliRunner().invoke(main, ["train-nn", str(tmp_path / "bad.csv"), "-o", str(out), "-q"])
    assert res.exit_code == 1 and "lacks column(s) dphi_z" in res.output
