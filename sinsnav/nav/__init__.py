"""Navigation: strapdown, error model, filter and smoother, and the stages that drive them for
a log: :mod:`.inputs` (what a log is solved from), :mod:`.aiding` (its measurement sources),
:mod:`.align` (each segment's start), :mod:`.segments` (each segment filtered and smoothed),
:mod:`.solution` (the outputs composed from the smoothed errors). See
:mod:`sinsnav.nav.states` for the named state indices every stage uses."""
