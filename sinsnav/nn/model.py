"""The paper's network (eq. 11) for inference, in numpy only (``process`` never imports torch).

    dphi_z = sum_j W2_j * act(W1_j * x + b1_j) + b2,      j = 1..N

with the input and output scaling stored with the model::

    x = (dphi_y - in_offset) / in_scale,     dphi_z = out_offset + out_scale * net(x)

``act`` is ``tanh`` (default; MATLAB's "tansig", the one under which Table 1 passes through the
origin) or ``logistic`` (1 / (1 + exp(-u))). The signals: dphi_y and dphi_z are the paper's
attitude errors about its y and z axes (:func:`sinsnav.nav.states.paper_axes`), of the
free-running inertial solution. A model states its units ("rad" or "arcmin");
:meth:`NNModel.predict` works in them, :meth:`NNModel.predict_rad` in radians.

Model files are plain JSON (never pickle), safe to load from a stranger; the format::

    {
      "format": "sinsnav-nn", "format_version": 1,
      "n_hidden": 10, "activation": "tanh",
      "weights": {"w1": [...N], "b1": [...N], "w2": [...N], "b2": 0.0},
      "scaling": {"in_offset": 0.0, "in_scale": 1.0, "out_offset": 0.0, "out_scale": 1.0},
      "units": {"input": "rad", "output": "rad"},
      "signals": {"input": "dphi_y", "output": "dphi_z"},
      "metadata": {"name": ..., "sinsnav_version": ..., "created": ISO-8601 UTC,
                   "training_inputs": [{"path": ..., "sha256": ...}], "validation": {...}}
    }
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import ModelError
from ..limits import MAX_HIDDEN_UNITS  # the paper uses 10

FORMAT = "sinsnav-nn"
FORMAT_VERSION = 1
ACTIVATIONS = ("tanh", "logistic")
UNITS = ("rad", "arcmin", "unknown")
ARCMIN = math.pi / (180.0 * 60.0)  # rad per arc-minute
SCALE_RANGE = (1e-12, 1e12)  # |in_scale|, |out_scale|: rad signals are ~1e-6..1e-1
MAX_WEIGHT = 1e9  # |weights|, |offsets| (training gives values of order 1-10)


def activate(u: np.ndarray, activation: str) -> np.ndarray:
    """The hidden activation: tanh, or the logistic function 1 / (1 + exp(-u))."""
    if activation == "tanh":
        return np.tanh(u)
    if activation == "logistic":
        # 0.5 (1 + tanh(u/2)) is the logistic function without overflow for large |u|
        return 0.5 * (1.0 + np.tanh(0.5 * u))
    raise ModelError(f"unknown activation {activation!r}; known: {', '.join(ACTIVATIONS)}")


@dataclass(frozen=True)
class NNModel:
    """One input, ``n_hidden`` hidden units, one output (eq. 11), with scaling and metadata.

    Attributes
    ----------
    w1, b1, w2 : ndarray, shape (N,)
        Input weights, hidden biases, output weights.
    b2 : float
        Output bias.
    activation : str
        "tanh" or "logistic".
    in_offset, in_scale, out_offset, out_scale : float
        Scaling (module docstring), in the model's units.
    input_unit, output_unit : str
        "rad", "arcmin" or "unknown" (a demonstration: applied in arc-minutes).
    metadata : dict
        name, sinsnav_version, created, training_inputs (path, sha256), validation errors.
    """

    w1: np.ndarray
    b1: np.ndarray
    w2: np.ndarray
    b2: float
    activation: str = "tanh"
    in_offset: float = 0.0
    in_scale: float = 1.0
    out_offset: float = 0.0
    out_scale: float = 1.0
    input_unit: str = "rad"
    output_unit: str = "rad"
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("w1", "b1", "w2"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float).ravel())
        for name in ("b2", "in_offset", "in_scale", "out_offset", "out_scale"):
            v = getattr(self, name)
            if isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool):
                object.__setattr__(self, name, float(v))
        _validate(self, None)

    @property
    def n_hidden(self) -> int:
        return int(self.w1.size)

    def net(self, x_scaled) -> np.ndarray:
        """eq. 11 on the scaled input: sum_j W2_j act(W1_j x + b1_j) + b2, same shape as x."""
        from ..limits import NN_CHUNK_SAMPLES

        x = np.asarray(x_scaled, dtype=float)
        flat = x.ravel()
        out = np.empty(flat.size)
        # in chunks: the hidden layer of every sample at once would be (samples, units)
        for a in range(0, flat.size, NN_CHUNK_SAMPLES):
            xs = flat[a : a + NN_CHUNK_SAMPLES]
            hidden = activate(np.multiply.outer(xs, self.w1) + self.b1, self.activation)
            out[a : a + xs.size] = hidden @ self.w2 + self.b2
        return out.reshape(x.shape)

    def predict(self, x) -> np.ndarray:
        """dphi_z from dphi_y, both in the model's units; any shape, returned alike."""
        x = np.asarray(x, dtype=float)
        return self.out_offset + self.out_scale * self.net((x - self.in_offset) / self.in_scale)

    def _unit(self, unit: str) -> float:
        return 1.0 if unit == "rad" else ARCMIN  # "arcmin", and "unknown" taken as arcmin

    def predict_rad(self, dphi_y_rad) -> np.ndarray:
        """dphi_z in rad from dphi_y in rad (a model with unknown units is applied in arcmin,
        the unit of the paper's figures)."""
        x = np.asarray(dphi_y_rad, dtype=float) / self._unit(self.input_unit)
        return self.predict(x) * self._unit(self.output_unit)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "n_hidden": self.n_hidden,
            "activation": self.activation,
            "formula": "out_offset + out_scale * (sum_j w2_j act(w1_j (x - in_offset) / in_scale"
            " + b1_j) + b2)",
            "weights": {
                "w1": self.w1.tolist(), "b1": self.b1.tolist(), "w2": self.w2.tolist(),
                "b2": self.b2,
            },
            "scaling": {
                "in_offset": self.in_offset, "in_scale": self.in_scale,
                "out_offset": self.out_offset, "out_scale": self.out_scale,
            },
            "units": {"input": self.input_unit, "output": self.output_unit},
            "signals": {"input": "dphi_y", "output": "dphi_z"},
            "metadata": self.metadata,
        }  # fmt: skip

    def to_json(self) -> str:
        """The model file's text (floats written with full precision: reading it back gives
        the same model bit for bit)."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"

    @classmethod
    def from_dict(cls, d: Any, source: str | Path | None = None) -> NNModel:
        return _from_dict(d, source)

    @classmethod
    def from_json(cls, text: str, source: str | Path | None = None) -> NNModel:
        try:
            d = json.loads(text)
        except (ValueError, RecursionError) as err:
            raise ModelError(f"not a JSON model file: {err}", source) from err
        return _from_dict(d, source)

    def save(self, path: str | Path) -> None:
        """Write the model file atomically (temporary file, then rename)."""
        import os
        import tempfile

        path = Path(path)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent or ".")
        try:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a model is an ordinary file
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(self.to_json())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


def _validate(m: NNModel, source) -> None:
    if m.activation not in ACTIVATIONS:
        raise ModelError(
            f"unknown activation {m.activation!r}; known: {', '.join(ACTIVATIONS)}", source
        )
    n = m.w1.size
    if n < 1:
        raise ModelError("the model has no hidden units", source)
    for name in ("b1", "w2"):
        if getattr(m, name).size != n:
            raise ModelError(
                f"weights.{name} has {getattr(m, name).size} values, w1 has {n}", source
            )
    for name in ("w1", "b1", "w2"):
        a = getattr(m, name)
        if not np.all(np.isfinite(a)):
            raise ModelError(f"weights.{name} has a non-finite value at index "
                             f"{int(np.flatnonzero(~np.isfinite(a))[0])}", source)  # fmt: skip
    for name in ("b2", "in_offset", "in_scale", "out_offset", "out_scale"):
        v = getattr(m, name)
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ModelError(f"{name} must be a finite number, got {v!r}", source)
    if m.in_scale == 0 or m.out_scale == 0:
        raise ModelError("in_scale and out_scale must be nonzero", source)
    if n > MAX_HIDDEN_UNITS:
        raise ModelError(
            f"the model has {n} hidden units, more than the {MAX_HIDDEN_UNITS} "
            "a model may have: refused",
            source,
        )
    for name in ("in_scale", "out_scale"):
        v = abs(getattr(m, name))
        if not SCALE_RANGE[0] <= v <= SCALE_RANGE[1]:
            raise ModelError(
                f"{name} is {getattr(m, name)!r}, outside the sane range "
                f"{SCALE_RANGE[0]:g} .. {SCALE_RANGE[1]:g} (in magnitude): refused",
                source,
            )
    for name in ("w1", "b1", "w2"):
        a = np.abs(getattr(m, name))
        if a.max() > MAX_WEIGHT:
            raise ModelError(
                f"weights.{name} has a value of magnitude {a.max():g} at index "
                f"{int(np.argmax(a))}, more than {MAX_WEIGHT:g}: refused",
                source,
            )
    for name in ("b2", "in_offset", "out_offset"):
        if abs(getattr(m, name)) > MAX_WEIGHT:
            raise ModelError(
                f"{name} is {getattr(m, name)!r}, of magnitude more than {MAX_WEIGHT:g}: refused",
                source,
            )
    for name in ("input_unit", "output_unit"):
        if getattr(m, name) not in UNITS:
            raise ModelError(
                f"units.{name.split('_')[0]} is {getattr(m, name)!r}; known: {', '.join(UNITS)}",
                source,
            )


def _get(d: Any, key: str, source, where: str = "") -> Any:
    if not isinstance(d, dict):
        raise ModelError(f"{where or 'the model'} must be a JSON object", source)
    if key not in d:
        raise ModelError(f"missing key {where + '.' if where else ''}{key}", source)
    return d[key]


def _number(v: Any, name: str, source) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ModelError(f"{name} must be a number, got {v!r}", source)
    if not math.isfinite(v):
        raise ModelError(f"{name} is not finite", source)
    return float(v)


def _vector(v: Any, name: str, source) -> np.ndarray:
    if not isinstance(v, list) or not all(
        isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
    ):
        raise ModelError(f"{name} must be a list of numbers", source)
    a = np.asarray(v, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ModelError(f"{name} has a non-finite value", source)
    return a


def _from_dict(d: Any, source) -> NNModel:
    fmt = _get(d, "format", source)
    if fmt != FORMAT:
        raise ModelError(f"format is {fmt!r}, not {FORMAT!r}: not a sinsnav network model", source)
    version = _get(d, "format_version", source)
    if version != FORMAT_VERSION:
        raise ModelError(
            f"format_version {version!r} is not supported (this sinsnav reads {FORMAT_VERSION})",
            source,
        )
    n = _get(d, "n_hidden", source)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ModelError(f"n_hidden must be a positive integer, got {n!r}", source)
    if n > MAX_HIDDEN_UNITS:
        raise ModelError(
            f"n_hidden is {n}, more than the {MAX_HIDDEN_UNITS} hidden units a "
            "model may have: refused",
            source,
        )
    act = _get(d, "activation", source)
    if act not in ACTIVATIONS:
        raise ModelError(f"unknown activation {act!r}; known: {', '.join(ACTIVATIONS)}", source)
    w = _get(d, "weights", source)
    vec = {k: _vector(_get(w, k, source, "weights"), f"weights.{k}", source)
           for k in ("w1", "b1", "w2")}  # fmt: skip
    for k, a in vec.items():
        if a.shape != (n,):
            raise ModelError(f"weights.{k} has {a.size} values, n_hidden is {n}", source)
    b2 = _number(_get(w, "b2", source, "weights"), "weights.b2", source)
    sc = _get(d, "scaling", source)
    scale = {k: _number(_get(sc, k, source, "scaling"), f"scaling.{k}", source)
             for k in ("in_offset", "in_scale", "out_offset", "out_scale")}  # fmt: skip
    un = _get(d, "units", source)
    units = {k: _get(un, k, source, "units") for k in ("input", "output")}
    for k, u in units.items():
        if u not in UNITS:
            raise ModelError(f"units.{k} is {u!r}; known: {', '.join(UNITS)}", source)
    meta = d.get("metadata", {})
    if not isinstance(meta, dict):
        raise ModelError("metadata must be a JSON object", source)
    try:
        return NNModel(
            w1=vec["w1"], b1=vec["b1"], w2=vec["w2"], b2=b2, activation=act,
            input_unit=units["input"], output_unit=units["output"], metadata=meta, **scale,
        )  # fmt: skip
    except ModelError as err:
        raise ModelError(err.detail, source) from None


# --------------------------------------------------------------------------------------------
# Built-in models

# The paper's Table 1 (N = 10): W1_j, b1_j, W2_j, and b2.
PAPER_TABLE1_W1 = (-0.30639, -0.24279, -0.81676, 0.77613, 0.70436, 0.50619, 0.49471, -8.328,
                   -1.2699, 7.4136)  # fmt: skip
PAPER_TABLE1_B1 = (-0.61104, -0.33402, 0.33562, -0.54578, -0.32894, -1.0004, 0.86287,
                   -0.65227, -0.23503, 1.2289)  # fmt: skip
PAPER_TABLE1_W2 = (-0.090224, 0.085193, 1.019, -1.4096, -0.32944, -1.43, -0.053598, -2.5954,
                   1.4202, -5.1152)  # fmt: skip
PAPER_TABLE1_B2 = 0.93935

PAPER_TABLE1_WARNING = (
    "paper-table1 is a demonstration: the weights of the paper's Table 1 with tanh, whose input "
    "scaling and units the paper does not give (applied here unscaled, in arc-minutes, the unit "
    "of its figures); it is not a correction for any real IMU"
)


def paper_table1(activation: str = "tanh") -> NNModel:
    """The paper's Table 1 network, unit scaling, units unknown (no warning; see load_model)."""
    return NNModel(
        w1=np.array(PAPER_TABLE1_W1), b1=np.array(PAPER_TABLE1_B1), w2=np.array(PAPER_TABLE1_W2),
        b2=PAPER_TABLE1_B2, activation=activation, input_unit="unknown", output_unit="unknown",
        metadata={
            "name": "paper-table1",
            "source": "Kolomiiets et al., Table 1 (eq. 11); activation tanh ('tansig')",
            "note": PAPER_TABLE1_WARNING,
        },
    )  # fmt: skip


BUILTIN_MODELS = {"paper-table1": paper_table1}


def load_model(path_or_name: str | Path) -> NNModel:
    """A model from a JSON file, or a built-in one by name (``paper-table1``, which warns).

    Raises :class:`~sinsnav.errors.ModelError` naming the file and the problem.
    """
    name = str(path_or_name)
    if name in BUILTIN_MODELS and not Path(name).exists():
        warnings.warn(PAPER_TABLE1_WARNING, stacklevel=2)
        return BUILTIN_MODELS[name]()
    from ..files import read_regular
    from ..limits import MAX_MODEL_FILE_BYTES

    path = Path(path_or_name)
    if not path.exists():
        raise ModelError(f"no such model file (built-in models: {', '.join(BUILTIN_MODELS)})", path)
    try:
        text = read_regular(path, MAX_MODEL_FILE_BYTES, ModelError, "model file").decode("utf-8")
    except UnicodeDecodeError as err:
        raise ModelError(f"cannot read model file: {err}", path) from err
    return NNModel.from_json(text, path)


def new_metadata(**extra: Any) -> dict[str, Any]:
    """Metadata common to every model written: sinsnav version and creation time (UTC)."""
    meta: dict[str, Any] = {
        "sinsnav_version": __version__,
        "created": datetime.now(UTC).replace(microsecond=0).isoformat(),
    }
    meta.update(extra)
    return meta
