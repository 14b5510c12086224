"""The chi-square gates of the measurement updates (an innovation whose squared normalised
size exceeds its gate is rejected), and the updates that observe heading: plain values in a
module without numba, so that the report can use them without loading the compiled
measurement models."""

from __future__ import annotations

# chi-square 3-dof at 1 - 1e-4: a fix this inconsistent with the inertial solution is a glitch.
GATE_3DOF = 21.11
# chi-square 2-dof at 1 - 1e-4
GATE_2DOF = 18.42
# chi-square 1-dof at 1 - 1e-4
GATE_1DOF = 15.14

# the sources that observe heading after the start, by the names of their updates (the
# innovation table's ``source``), with the words the summary and the report use for them
HEADING_AIDS = {"mag": "magnetometer", "nhc": "motion (ground vehicle)", "odometry": "odometry"}
