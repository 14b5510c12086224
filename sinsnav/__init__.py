"""sinsnav: offline INS/GNSS smoothing of flight logs.

Conventions, written once (every module follows them):

Frames
    ``n``  local-level navigation frame, North-East-Down (NED).
    ``b``  body frame, Forward-Right-Down (FRD), the IMU's axes after the reader.
    ``e``  Earth-centred Earth-fixed (WGS-84).
    ROS data (ENU world, FLU body) is converted to NED/FRD by its reader, once.

Names
    ``vec_n`` is a vector expressed in frame n; ``mat_nb`` (a direction-cosine matrix)
    projects from b to n: ``vec_n = mat_nb @ vec_b``.

Units (SI unless the name says otherwise)
    time: integer microseconds on the log clock (``time_us``; every stream field whose name
    ends in ``_us`` is such a stamp, and :func:`sinsnav.time.rescale_stamps` moves them all
    where a log is solved on GPS time); float seconds (``t``) for computation. Angles: radians
    inside the library, ``*_deg`` in names and files.
    Angular rate rad/s, specific force m/s^2 (gravity excluded: at rest, level, an FRD
    accelerometer reads (0, 0, -g)). Latitude/longitude in radians internally, degrees in
    streams and files (``lat_deg``). Heights in metres with the datum stated.

Attitude error (the 15-state model)
    psi-angle form: ``mat_nb_est = (I + [psi x]) @ mat_nb_true``; position and velocity
    errors are estimate minus truth, position in metres NED. This is the sign convention of
    the paper's eq. 7 (its A_i block is -[f x]).
"""

__version__ = "0.1.0"

# Before any kernel module imports numba: where the compiled kernels are cached (a user
# folder when the package's own is not writable; see sinsnav/jit.py).
from .jit import configure_cache as _configure_cache

_configure_cache()
