"""What ``process`` writes for a log, as the tests expect it (one list, for every test that
checks a run's output folder)."""

from __future__ import annotations

# the files of one simulated log's run with the default formats; the simulated logs carry an
# onboard attitude (ATT), so the onboard copy is among them, and no vibration record (VIBE)
SIM_LOG_OUTPUTS = (
    "trajectory.csv",
    "forward.csv",
    "states.csv",
    "innovations.csv",
    "onboard.csv",
    "summary.json",
)
