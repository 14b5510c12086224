"""The chi-square gates of the measurement updates (an innovation whose squared normalised
size exceeds its gate is rejected): plain numbers in a module without numba, so that the
report can draw them without loading the compiled measurement models."""

from __future__ import annotations

# chi-square 3-dof at 1 - 1e-4: a fix this inconsistent with the inertial solution is a glitch.
GATE_3DOF = 21.11
# chi-square 2-dof at 1 - 1e-4
GATE_2DOF = 18.42
# chi-square 1-dof at 1 - 1e-4
GATE_1DOF = 15.14
