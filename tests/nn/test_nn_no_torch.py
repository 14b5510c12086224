"""torch is imported only by training: not by the package, the model, the observability
analysis, or the commands that do not train."""

from __future__ import annotations

import subprocess
import sys

CHECK = """
import sys
import sinsnav, sinsnav.nn, sinsnav.nn.model, sinsnav.training.data, sinsnav.analysis.observability
import sinsnav.nav.states
from click.testing import CliRunner
from sinsnav.cli.main import main
r = CliRunner().invoke(main, ["observability"])
assert r.exit_code == 0 and "Rank: 13 of 15" in r.output, r.output
r = CliRunner().invoke(main, ["train-nn", "--help"])
assert r.exit_code == 0, r.output
import warnings
warnings.simplefilter("ignore")
sinsnav.nn.model.load_model("paper-table1").predict(0.1)
print("torch" in sys.modules, "sympy" in sys.modules)
"""


def test_torch_not_loaded():
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False"]
