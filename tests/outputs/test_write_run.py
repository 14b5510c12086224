"""An interrupted write leaves none of its run's files: a batch's timeout (SIGTERM in the
worker, raised as SystemExit), Ctrl-C (KeyboardInterrupt) or an error while the outputs are
being written removes the files of the set already written, once the ones being written are
done; the summary, written last, never marks a partial set complete."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

import sinsnav.outputs as outputs
from sinsnav.pipeline import process_file

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / "sample_logs" / "short.bin"
CONFIG = ROOT / "sample_logs" / "short.toml"


@pytest.mark.parametrize("stop", [SystemExit(143), KeyboardInterrupt(), OSError("disk full")])
def test_an_interrupted_write_leaves_no_file_of_its_run(tmp_path, monkeypatch, stop):
    other_done = threading.Event()

    def states_then_stop(*a, **k):
        # the other writer thread gets its file done first, so that one file of the set
        # exists when the interruption comes
        other_done.wait(30)
        raise stop

    real_traj = outputs.trajectory_spec

    def trajectory(*a, **k):
        spec = real_traj(*a, **k)
        other_done.set()
        return spec

    monkeypatch.setattr(outputs, "states_spec", states_then_stop)
    monkeypatch.setattr(outputs, "trajectory_spec", trajectory)
    with pytest.raises(type(stop)):
        process_file(SHORT, tmp_path, CONFIG)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_write_that_is_not_interrupted_keeps_the_tables_order(tmp_path):
    s = process_file(SHORT, tmp_path, CONFIG)
    assert s["outputs"][:4] == [
        "short.trajectory.csv",
        "short.forward.csv",
        "short.states.csv",
        "short.innovations.csv",
    ]
    assert s["outputs"][-1] == "short.summary.json"
    assert {p.name for p in tmp_path.iterdir()} == set(s["outputs"])
