"""Training the paper's network with torch: the only module of sinsnav that imports torch.

Full-batch L-BFGS in float64 (a network of 3N + 1 parameters and a few thousand samples needs
no mini-batches), input and output standardised on the training segments (the scaling is stored
with the model), validation on whole held-out segments, early stopping on the validation loss,
deterministic: the same inputs, options and seed give the same model bit for bit (weights from
a seeded numpy generator, ``torch.use_deterministic_algorithms(True)``, one thread).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, ModelError, SinsnavError
from ..nn.model import ACTIVATIONS, NNModel, new_metadata
from .data import read_training_csv, sha256_file

# callback(epoch, max_epochs, train_loss, val_loss or None); losses are MSE in scaled units
Progress = Callable[[int, int, float, "float | None"], None]


def _import_torch():
    try:
        import torch
    except ImportError as err:
        raise SinsnavError(
            "training the network needs torch: pip install 'sinsnav[nn]' (or pip install torch)"
        ) from err
    return torch


@dataclass
class TrainReport:
    """What training did. Errors are in the output's units (rad for CSV inputs)."""

    n_segments: int
    train_segments: list[int]
    val_segments: list[int]
    n_train: int
    n_val: int
    epochs: int
    stop_reason: str
    train_rmse: float
    val_rmse: float | None
    val_max_abs: float | None
    val_rel_error: float | None  # max |error| / range of dphi_z over the validation segments
    seed: int
    segment_names: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def split_segments(n_segments: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """(train, validation) segment indices: ``round(val_fraction * n)`` whole segments (at least
    one when ``val_fraction > 0`` and n >= 2; none with one segment), chosen by a numpy
    generator seeded with ``seed``."""
    if not 0.0 <= val_fraction < 1.0:
        raise ConfigError(f"val_fraction must be in [0, 1), got {val_fraction}")
    if n_segments < 2 or val_fraction == 0.0:
        return list(range(n_segments)), []
    n_val = min(n_segments - 1, max(1, round(val_fraction * n_segments)))
    perm = np.random.default_rng(seed).permutation(n_segments)
    return sorted(int(i) for i in perm[n_val:]), sorted(int(i) for i in perm[:n_val])


def initial_weights(n_hidden: int, seed: int) -> dict[str, np.ndarray]:
    """Seeded initial weights for standardised input: slopes of either sign, |w1| in
    [0.5, 2.5], the units' centres -b1/w1 spread over [-2, 2], small output weights."""
    rng = np.random.default_rng(seed)
    w1 = rng.uniform(0.5, 2.5, n_hidden) * rng.choice([-1.0, 1.0], n_hidden)
    b1 = -w1 * rng.uniform(-2.0, 2.0, n_hidden)
    w2 = rng.normal(0.0, 0.5 / math.sqrt(n_hidden), n_hidden)
    return {"w1": w1, "b1": b1, "w2": w2, "b2": np.zeros(1)}


def _net(torch, x, p, activation):
    u = x[:, None] * p["w1"][None, :] + p["b1"][None, :]
    h = torch.tanh(u) if activation == "tanh" else torch.sigmoid(u)
    return h @ p["w2"] + p["b2"][0]


def torch_forward(model: NNModel, x) -> np.ndarray:
    """The model evaluated by torch (float64), for checking the numpy inference against."""
    torch = _import_torch()
    p = {
        "w1": torch.tensor(model.w1, dtype=torch.float64),
        "b1": torch.tensor(model.b1, dtype=torch.float64),
        "w2": torch.tensor(model.w2, dtype=torch.float64),
        "b2": torch.tensor([model.b2], dtype=torch.float64),
    }
    x = np.asarray(x, dtype=float)
    xs = torch.tensor(((x - model.in_offset) / model.in_scale).ravel(), dtype=torch.float64)
    with torch.no_grad():
        y = _net(torch, xs, p, model.activation)
    return (model.out_offset + model.out_scale * y.numpy()).reshape(x.shape)


def train(
    x_segments: Sequence[np.ndarray],
    y_segments: Sequence[np.ndarray],
    n_hidden: int = 10,
    activation: str = "tanh",
    seed: int = 0,
    val_fraction: float = 0.25,
    *,
    max_epochs: int = 100,
    iters_per_epoch: int = 25,
    patience: int = 8,
    weight_decay: float = 0.0,
    callback: Progress | None = None,
    units: tuple[str, str] = ("rad", "rad"),
    segment_names: Sequence[str] | None = None,
    training_inputs: list[dict[str, Any]] | None = None,
    created: str | None = None,
) -> tuple[NNModel, TrainReport]:
    """Fit eq. 11 to segments of (dphi_y, dphi_z).

    Parameters
    ----------
    x_segments, y_segments : sequences of ndarray, shape (n_i,)
        dphi_y and dphi_z per segment, in ``units`` (rad for the CSV inputs).
    n_hidden, activation : int, str
        N hidden units; "tanh" or "logistic".
    seed : int
        Seeds the validation split and the initial weights.
    val_fraction : float
        Fraction of the segments held out whole for validation (:func:`split_segments`).
    max_epochs, iters_per_epoch : int
        An epoch is one L-BFGS step of up to ``iters_per_epoch`` iterations over the full
        training set (strong-Wolfe line search, history 50).
    patience : int
        Stop when the validation loss has not improved by 1e-6 (relative) for this many
        epochs; the weights of the best validation epoch are kept. Without validation
        segments, stop when the training loss stops improving likewise.
    weight_decay : float
        Optional L2 penalty on the weights (scaled units), default none.
    callback : callable, optional
        ``callback(epoch, max_epochs, train_loss, val_loss)`` after each epoch.
    units : (str, str)
        Input and output units written to the model ("rad" or "arcmin").
    training_inputs : list of {"path", "sha256"}, optional
        Written to the model's metadata.
    created : str, optional
        Creation time for the metadata (default now, UTC); fixed in reproducibility tests.

    Returns
    -------
    (NNModel, TrainReport)
    """
    if activation not in ACTIVATIONS:
        raise ConfigError(f"unknown activation {activation!r}; known: {', '.join(ACTIVATIONS)}")
    if n_hidden < 1:
        raise ConfigError(f"the network needs at least one hidden unit, got {n_hidden}")
    xs, ys = _checked_segments(x_segments, y_segments)
    tr, va = split_segments(len(xs), val_fraction, seed)
    if val_fraction > 0 and not va:
        warnings.warn(
            "one training segment: no whole segment can be held out, so no validation and no "
            "early stopping on it",
            stacklevel=2,
        )
    d = _scaled(xs, ys, tr, va)
    torch = _import_torch()
    schedule = _Schedule(max_epochs, iters_per_epoch, patience, weight_decay)
    fit = _fit(torch, d, n_hidden, activation, seed, schedule, callback)
    model = NNModel(
        w1=fit.w["w1"], b1=fit.w["b1"], w2=fit.w["w2"], b2=float(fit.w["b2"][0]),
        activation=activation, in_offset=d.in_off, in_scale=d.in_sc, out_offset=d.out_off,
        out_scale=d.out_sc, input_unit=units[0], output_unit=units[1],
    )  # fmt: skip
    report = _report(model, d, tr, va, fit, seed, segment_names)
    training = {
        "optimizer": "L-BFGS (full batch, float64, strong Wolfe)", "seed": seed,
        "val_fraction": val_fraction, **asdict(schedule), "torch_version": torch.__version__,
    }  # fmt: skip
    meta = new_metadata(
        training_inputs=training_inputs or [],
        training=training,
        validation=_validation_metadata(report, units[1]),
    )
    if created is not None:
        meta["created"] = created
    return replace(model, metadata=meta), report


def _validation_metadata(report: TrainReport, unit: str) -> dict[str, Any]:
    """The model metadata's ``validation`` block: the split and the errors, in ``unit``."""
    return {
        "n_segments": report.n_segments, "train_segments": report.train_segments,
        "val_segments": report.val_segments, "segment_names": report.segment_names,
        "train_rmse": report.train_rmse, "val_rmse": report.val_rmse,
        "val_max_abs": report.val_max_abs, "val_rel_error": report.val_rel_error,
        "units": unit, "stop": report.stop_reason,
    }  # fmt: skip


def _checked_segments(x_segments, y_segments) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The segments as flat float arrays; ModelError for unequal, empty or non-finite ones."""
    if len(x_segments) != len(y_segments) or not x_segments:
        raise ModelError(
            f"need as many dphi_y as dphi_z segments, at least one; got {len(x_segments)} and "
            f"{len(y_segments)}"
        )
    xs = [np.asarray(x, dtype=float).ravel() for x in x_segments]
    ys = [np.asarray(y, dtype=float).ravel() for y in y_segments]
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        if x.shape != y.shape or x.size == 0:
            raise ModelError(f"segment {i}: dphi_y has {x.size} samples, dphi_z {y.size}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ModelError(f"segment {i}: non-finite dphi_y or dphi_z")
    return xs, ys


@dataclass
class _Data:
    """Training and validation samples, and the standardisation of the training ones."""

    x_tr: np.ndarray
    y_tr: np.ndarray
    x_va: np.ndarray
    y_va: np.ndarray
    in_off: float
    in_sc: float
    out_off: float
    out_sc: float


def _scaled(xs, ys, tr: list[int], va: list[int]) -> _Data:
    x_tr = np.concatenate([xs[i] for i in tr])
    y_tr = np.concatenate([ys[i] for i in tr])
    x_va = np.concatenate([xs[i] for i in va]) if va else np.zeros(0)
    y_va = np.concatenate([ys[i] for i in va]) if va else np.zeros(0)
    in_off, in_sc = float(np.mean(x_tr)), float(np.std(x_tr))
    out_off, out_sc = float(np.mean(y_tr)), float(np.std(y_tr))
    if not in_sc > 0 or not out_sc > 0:
        raise ModelError("dphi_y or dphi_z is constant over the training segments: nothing to fit")
    return _Data(x_tr, y_tr, x_va, y_va, in_off, in_sc, out_off, out_sc)


@dataclass
class _Fit:
    w: dict[str, np.ndarray]  # the weights of the best epoch
    epoch: int  # epochs run
    best_epoch: int
    stop: str


@dataclass(frozen=True)
class _Schedule:
    """The epochs of :func:`_fit` (see :func:`train`); in this order in the metadata."""

    max_epochs: int
    iters_per_epoch: int
    patience: int
    weight_decay: float


def _fit(torch, d: _Data, n_hidden, activation, seed, schedule: _Schedule, callback) -> _Fit:
    """L-BFGS epochs with early stopping (see :func:`train`), deterministic and on one thread
    (torch's settings restored after)."""
    max_epochs, iters_per_epoch = schedule.max_epochs, schedule.iters_per_epoch
    patience, weight_decay = schedule.patience, schedule.weight_decay
    was_det = torch.are_deterministic_algorithms_enabled()
    threads = torch.get_num_threads()
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(1)
    try:
        torch.manual_seed(seed)
        f64 = torch.float64
        p = {k: torch.tensor(v, dtype=f64, requires_grad=True)
             for k, v in initial_weights(n_hidden, seed).items()}  # fmt: skip
        xt = torch.tensor((d.x_tr - d.in_off) / d.in_sc, dtype=f64)
        yt = torch.tensor((d.y_tr - d.out_off) / d.out_sc, dtype=f64)
        xv = torch.tensor((d.x_va - d.in_off) / d.in_sc, dtype=f64)
        yv = torch.tensor((d.y_va - d.out_off) / d.out_sc, dtype=f64)
        opt = torch.optim.LBFGS(
            list(p.values()), lr=1.0, max_iter=iters_per_epoch, history_size=50,
            line_search_fn="strong_wolfe", tolerance_grad=1e-12, tolerance_change=1e-16,
        )  # fmt: skip

        def loss_fn():
            loss = torch.mean((_net(torch, xt, p, activation) - yt) ** 2)
            if weight_decay:
                loss = loss + weight_decay * (p["w1"].square().sum() + p["w2"].square().sum())
            return loss

        def closure():
            opt.zero_grad()
            loss = loss_fn()
            loss.backward()
            return loss

        def snapshot():
            return {k: v.detach().clone() for k, v in p.items()}

        has_val = d.x_va.size > 0
        best = snapshot()
        best_loss, best_epoch, epoch, stop = math.inf, 0, 0, "max_epochs"
        for epoch in range(1, max_epochs + 1):
            opt.step(closure)
            with torch.no_grad():
                train_loss = float(loss_fn())
                val_loss = None
                if has_val:
                    val_loss = float(torch.mean((_net(torch, xv, p, activation) - yv) ** 2))
            if not math.isfinite(train_loss):
                stop = "diverged (non-finite loss); best earlier weights kept"
                break
            if callback is not None:
                callback(epoch, max_epochs, train_loss, val_loss)
            watched = val_loss if val_loss is not None else train_loss
            if watched < best_loss * (1.0 - 1e-6):
                best, best_loss, best_epoch = snapshot(), watched, epoch
            elif epoch - best_epoch >= patience:
                stop = "early stopping" if has_val else "converged"
                break
        w = {k: v.numpy().astype(float) for k, v in best.items()}
    finally:
        torch.use_deterministic_algorithms(was_det)
        torch.set_num_threads(threads)
    return _Fit(w, epoch, best_epoch, stop)


def _report(model: NNModel, d: _Data, tr, va, fit: _Fit, seed: int, segment_names) -> TrainReport:
    err_tr = model.predict(d.x_tr) - d.y_tr
    val_rmse = val_max = val_rel = None
    if va:
        err_va = model.predict(d.x_va) - d.y_va
        val_rmse = float(np.sqrt(np.mean(err_va**2)))
        val_max = float(np.max(np.abs(err_va)))
        rng_va = float(np.ptp(d.y_va))
        val_rel = val_max / rng_va if rng_va > 0 else None
    return TrainReport(
        n_segments=len(tr) + len(va), train_segments=tr, val_segments=va,
        n_train=int(d.x_tr.size), n_val=int(d.x_va.size), epochs=fit.epoch,
        stop_reason=f"{fit.stop} (best epoch {fit.best_epoch})",
        train_rmse=float(np.sqrt(np.mean(err_tr**2))), val_rmse=val_rmse, val_max_abs=val_max,
        val_rel_error=val_rel, seed=seed,
        segment_names=list(segment_names) if segment_names else [],
    )  # fmt: skip


def train_from_files(paths: Sequence[str | Path], **kwargs: Any) -> tuple[NNModel, TrainReport]:
    """:func:`train` on training CSVs (format: :mod:`sinsnav.training.data`), one or more segments
    each; the files' sha256 go into the model's metadata. Keyword arguments go to
    :func:`train`."""
    if not paths:
        raise ConfigError("train-nn needs at least one input file")
    segments = []
    inputs = []
    for path in paths:
        segs = read_training_csv(path)
        segments.extend(segs)
        inputs.append({"path": str(path), "sha256": sha256_file(path), "segments": len(segs)})
    names = [f"{Path(s.source).name}#{s.label}" for s in segments]
    return train(
        [s.dphi_y for s in segments], [s.dphi_z for s in segments], units=("rad", "rad"),
        segment_names=names, training_inputs=inputs, **kwargs,
    )  # fmt: skip


def _train_segments(
    segments, rows, inputs, min_temp_rate: float, max_heading_sd_deg: float, **kwargs: Any
) -> tuple[NNModel, TrainReport]:
    """:func:`train` on :class:`~sinsnav.training.data.TrainingSegment` s, with the metadata of
    processed-flight training (signals, input range, the segment rules, the segments table)."""
    rules = {"min_temp_rate_c_per_min": min_temp_rate, "max_heading_sd_deg": max_heading_sd_deg}
    if not segments:
        raise SinsnavError(
            "no training segment in the inputs (see the table: a segment needs a "
            "changing IMU temperature and a known dphi_z)"
        )
    names = [f"{Path(s.source).name}#{s.label}" for s in segments]
    model, report = train(
        [s.dphi_y for s in segments], [s.dphi_z for s in segments], units=("rad", "rad"),
        segment_names=names, training_inputs=inputs, **kwargs,
    )  # fmt: skip
    x_all = np.concatenate(
        [s.dphi_y for s in segments]
        + [np.asarray(s.x_range) for s in segments if getattr(s, "x_range", None) is not None]
    )
    meta = dict(model.metadata)
    meta.update(
        {
            "signals": {
                "input": "dphi_y_body: -integral of the smoothed body-y gyro drift (FRD) from the "
                "start of the processed segment, rad (sinsnav.nn.apply)",
                "output": "dphi_z: heading error of the free-running solution about the up axis, "
                "increment since the start of the processed segment, rad",
            },
            "input_range_rad": [float(x_all.min()), float(x_all.max())],
            "dphi_z_from": sorted({s.kind for s in segments}),
            "segment_rules": rules,
            "segments": [r for r in rows if r["status"] == "used"],
        }
    )
    return replace(model, metadata=meta), report


def train_from_signals(
    flights,
    min_temp_rate: float | None = None,
    max_heading_sd_deg: float | None = None,
    **kwargs: Any,
) -> tuple[NNModel, TrainReport, list[dict[str, Any]]]:
    """Train on processed flights in memory (:class:`sinsnav.training.data.FlightSignals`, e.g. from
    :func:`sinsnav.training.data.signals_from_simulation`): their segments, then :func:`train`
    (keyword arguments passed on). Returns the model, the report and the segments table."""
    from .data import MAX_HEADING_SD_DEG, MIN_TEMP_RATE_C_PER_MIN, training_segments

    rate = MIN_TEMP_RATE_C_PER_MIN if min_temp_rate is None else min_temp_rate
    sd = MAX_HEADING_SD_DEG if max_heading_sd_deg is None else max_heading_sd_deg
    segments, rows = [], []
    for f in flights:
        s, r = training_segments(f, rate, sd)
        segments.extend(s)
        rows.extend(r)
    inputs = [
        {
            "path": f.source,
            "kind": "memory" + ("+truth" if f.dphi_z_true is not None else ""),
            "segments": 0,
        }
        for f in flights
    ]
    model, report = _train_segments(segments, rows, inputs, rate, sd, **kwargs)
    return model, report, rows


def train_from_inputs(
    paths: Sequence[str | Path],
    on_input: Callable[[str], None] | None = None,
    on_table: Callable[[list[dict[str, Any]]], None] | None = None,
    config_file: str | Path | None = None,
    preset: str | None = None,
    min_temp_rate: float | None = None,
    max_heading_sd_deg: float | None = None,
    **kwargs: Any,
) -> tuple[NNModel, TrainReport, list[dict[str, Any]]]:
    """``sinsnav train-nn``: training CSVs, logs (processed here) and ``process`` outputs
    (:func:`sinsnav.training.data.load_input`), their segments, then :func:`train`.

    ``on_input(path)`` is called before each input, ``on_table(rows)`` with the table of the
    segments found and skipped before training. Returns the model, the report and the table.
    The model's metadata adds the signals' definition, the training input range
    (``input_range_rad``, which ``process --nn`` keeps to) and the table. Other keyword
    arguments (``n_hidden``, ``seed``, ``callback``, ...) go to :func:`train`.
    """
    from .data import MAX_HEADING_SD_DEG, MIN_TEMP_RATE_C_PER_MIN, load_input

    if not paths:
        raise ConfigError("train-nn needs at least one input")
    rate = MIN_TEMP_RATE_C_PER_MIN if min_temp_rate is None else min_temp_rate
    sd = MAX_HEADING_SD_DEG if max_heading_sd_deg is None else max_heading_sd_deg
    segments = []
    rows: list[dict[str, Any]] = []
    inputs = []
    failures = []
    for path in paths:
        if on_input is not None:
            on_input(str(path))
        try:
            segs, rep = load_input(path, config_file, preset, rate, sd)
        except SinsnavError as err:  # reported in the table; the other inputs go on
            failures.append(str(err))
            rows.append(
                {
                    "input": Path(path).name,
                    "segment": "-",
                    "start_s": 0.0,
                    "end_s": 0.0,
                    "duration_s": 0.0,
                    "temp_start_c": None,
                    "temp_end_c": None,
                    "temp_rate_c_per_min": None,
                    "dphi_z_from": "-",
                    "samples": 0,
                    "status": "failed",
                    "reason": err.detail,
                }
            )
            continue
        segments.extend(segs)
        rows.extend(rep.rows)
        inputs.append(
            {
                "path": str(path),
                "kind": rep.kind,
                "segments": rep.n_segments,
                "files": [
                    {"path": str(f), "sha256": sha256_file(f)}
                    for f in rep.files
                    if Path(f).is_file()
                ],
            }
        )
    if on_table is not None:
        on_table(rows)
    if not segments and failures:
        raise SinsnavError("no training segment in the inputs; " + "; ".join(failures))
    model, report = _train_segments(segments, rows, inputs, rate, sd, **kwargs)
    return model, report, rows
