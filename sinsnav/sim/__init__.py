"""Flight simulator with truth: ArduPilot DataFlash logs of multicopter flights whose true
trajectory, attitude and sensor errors are known exactly.

Use::

    from sinsnav.sim import simulate_flight, write_simulation, SCENARIOS
    res = simulate_flight("paper", seed=1, duration_s=600, imu_rate_hz=400)
    res.stream          # LogStream, exactly what the reader returns for the written .bin
    res.truth           # Truth: per-IMU-sample truth (arrays, see below)
    res.config          # {"imu": {...}, "gnss": {...}}: the sensor model (sinsnav.config)
    res.truth_params    # the TOML's [truth] table
    write_simulation(res, "out/flight.bin", truth_rate_hz=50)   # .bin, .truth.csv, .toml

Physics (:mod:`.trajectory`)
    The IMU is computed from an analytic trajectory by inverse kinematics, never by
    integrating anything: degree-9 polynomial segments (position C^4 across the knots) in a
    local grid mapped exactly to latitude, longitude and ellipsoidal height; velocity defined
    through the WGS-84 radii of curvature; f_b = mat_bn (dv_n/dt + (2 w_ie + w_en) x v_n - g_n)
    with Somigliana gravity; w_ib_b = w_nb_b + mat_bn (w_ie_n + w_en_n). Attitude: body z
    along minus the specific force, yaw commanded on its own (so course is not heading),
    small roll/pitch offsets while standing on the ground. Integrating ``truth.gyro_true`` and
    ``truth.accel_true`` (20 min at 400 Hz, fourth-order) reproduces the truth to below a
    millimetre and 1e-5 m/s (``tests/sim/test_kinematics.py``).

Clock and records
    IMU samples are instantaneous values (ArduPilot ``IMU``, kind SAMPLE) at exact multiples
    of the sample interval on the boot clock, from ``log_start_s`` (5 s after boot). GNSS fixes
    are measured on the GPS-time grid (whole multiples of the fix interval in GPS time of week,
    which is not aligned with the boot clock) and stamped ``TimeUS = measurement + delay``;
    ``GPS.GMS``/``GWk`` carry the measurement's GPS time, ``GPS1_DELAY_MS`` the delay. Record
    formats are ArduCopter 4.7's (:mod:`.dataflash`): FMT, UNIT, MULT, FMTU, VER, MSG, PARM,
    IMU (instance 0, temperature ``T``), GPS (Status 3), GPA, MAG and ATT (optional).
    Parameters use 4.7's names: ``GPS1_POS_X/Y/Z`` (lever arm; ``INS_POS1_*`` = 0),
    ``GPS1_DELAY_MS``, ``GPS1_TYPE``, ``GPS1_RATE_MS``, ``AHRS_ORIENTATION`` = 0.
    Heights: ``GPS.Alt`` is above mean sea level; 4.7's GPA has no ``Und`` but ``AEl``
    (altitude above the ellipsoid), written as Alt + a fixed undulation (``undulation_m``,
    27.00 m, close to EGM96 near Kyiv) in whole centimetres, so ``AEl - Alt`` is exact.
    GPA accuracies: ``HAcc`` = RMS of the north and east total position sds (for unequal
    sds, e.g. 6 and 5 m: 5.52 m), ``VAcc`` = down sd, ``SAcc`` = velocity sd per axis; "total"
    combines white and correlated parts. During an outage the receiver logs Status 1, 4
    satellites, its last position, zero velocity (``VV`` = 0) and accuracies of 99.99.
    MAG: a constant Earth field (50.5 uT, inclination 66.5 deg, declination 8 deg) rotated into
    the body, plus 0.3 uT noise, in milligauss. ATT: truth plus Gauss-Markov errors (roll and
    pitch sd 0.5 deg, tau 30 s; yaw sd 3 deg, tau 600 s), 10 Hz.

Sensor errors (:mod:`.sensors`), all seeded
    gyro = w_ib_b + drift + white,  drift = turn-on + Gauss-Markov + temperature-driven;
    accel = f_b + bias + white,     bias = turn-on + Gauss-Markov.
    White: per-sample sd = ARW (or VRW) / 60 * sqrt(rate). Gauss-Markov: exact discrete
    recursion, stationary start. Temperature: one warm-up profile for the three axes,
    ``T(t) = temp_start_c + temp_rise_c (1 - exp(-t / temp_tau_s))`` (t from boot), and
    ``drift_temp_i = k_i (T - temp_start_c)`` with per-axis coefficients ``temp_coef_deg_h_c``
    that belong to the gyro (the same for every seed, so that a map learned on one flight
    applies to another); the logged ``IMU.T`` adds 0.01 degC of noise.
    **temp_ratio** (the share of temperature-driven against independent drift)::

        temp_ratio = rms_i(k_i) * temp_rise_c / sqrt(gyro_bias_sd^2 + gyro_turn_on_sd^2)

    i.e. the full warm-up drift over the independent drift's per-axis sd. ``paper`` has 0.91;
    ``paper-temp`` 10. Setting ``temp_ratio`` (scenario field or override) scales the
    independent drift (GM sd and turn-on sd together) and keeps the temperature part.
    Each source draws from its own stream ``default_rng([seed, stream])``, so the same seed
    gives the same noise shapes in every scenario (paired comparisons) and switching MAG
    off changes nothing else.
    GNSS: white noise on position (N, E, D sds) and velocity; optional first-order
    Gauss-Markov position errors (``gnss_corr_sd_m``, ``gnss_corr_tau_s``); the antenna at
    ``lever_arm_m`` (body FRD, from the IMU): position + mat_nb l, velocity
    + mat_nb (w_eb_b x l); outages.

The sensor model written (``[imu]``, ``[gnss]``, :func:`.flight._filter_config`)
    The values a filter should use to stay consistent: the true ones, except that the
    temperature-driven drift, which is not a Gauss-Markov process, is folded into
    ``gyro_bias_sd_deg_h`` = sqrt(sd_GM^2 + D^2 tau / (2 tau_T)), D = rms(k) temp_rise_c,
    tau = gyro_bias_tau_s, tau_T = temp_tau_s (the random walk that covers the warm-up's
    change over tau_T at one sigma); and ``pos_sd_m`` is the total sd per axis (white and
    correlated). The true values are in ``[truth]`` (``[truth.parameters]``).

Truth (:class:`Truth`, every IMU sample, at the IMU point)
    time_us, lat_deg, lon_deg, alt_m (MSL, as GPS.Alt), height_m (ellipsoidal), vel_ned (N,3),
    roll_deg, pitch_deg, yaw_deg ([0, 360)), temp_c, accel_bias (N,3) m/s^2, gyro_drift (N,3)
    rad/s total, gyro_drift_temp (N,3) rad/s, gyro_drift_ind (property: total - temp),
    gyro_true, accel_true (N,3) the error-free IMU; gyro_drift_ned() the drift in NED.

Truth CSV columns (``OUT.truth.csv``, one row per ``1/truth_rate_hz``)
    ``time_s``            log clock, s
    ``lat_deg, lon_deg``  WGS-84, 1e-10 deg
    ``alt_m``             above mean sea level (the log's GPS Alt datum)
    ``vn_mps, ve_mps, vd_mps``  NED velocity
    ``roll_deg, pitch_deg, yaw_deg``  Z-Y-X Euler of body FRD vs NED, yaw in [0, 360)
    ``temp_c``            true IMU temperature
    ``accel_bias_{x,y,z}_mps2``       total accelerometer bias, body axes
    ``gyro_drift_{x,y,z}_deg_h``      total gyro drift, body axes
    ``gyro_drift_temp_{x,y,z}_deg_h`` its temperature-driven part
    ``gyro_drift_ind_{x,y,z}_deg_h``  its independent part (turn-on + Gauss-Markov)
    ``gyro_drift_{n,e,d}_deg_h``      the total drift in NED: the heading error sources
                                      (``_d`` is the rate of growth of an uncorrected INS's
                                      heading error, the paper's dphi_z source)

Segments
    ``result.segments`` (and ``[truth.segments]``) list the trajectory's pieces with their kind;
    ``ground``, ``hover``, ``cruise`` and ``line`` have no horizontal acceleration: there the
    heading is unobservable.

Scenarios: see :mod:`.scenarios` and ``sinsnav simulate --list``.

Extending
    A new error source: a field in :class:`Scenario` (overridable by name, ``--set`` on the
    command line), a new random stream number in :mod:`.sensors`, its truth in
    :class:`Truth` / the CSV.

Camera triggers (:mod:`.camera`)
    ``camera_interval_s`` > 0 (e.g. ``--set camera_interval_s=2``) adds ``CAM`` records every
    that many seconds on the ``line`` segments (the survey legs), with the camera at
    ``camera_lever_arm_m`` turned by ``camera_mount_rpy_deg``; ``result.camera_truth`` and
    ``OUT.events.truth.csv`` hold the camera's true state at each trigger, ``OUT.toml`` its
    ``[camera]`` table, ``result.stream.camera`` the events as the reader returns them.
"""

from .flight import SimResult, Truth, simulate_flight
from .output import TRUTH_COLUMNS, output_paths, write_simulation
from .scenarios import SCENARIOS, Scenario, resolve_scenario
from .trajectory import Segment

__all__ = [
    "SCENARIOS",
    "TRUTH_COLUMNS",
    "Scenario",
    "Segment",
    "SimResult",
    "Truth",
    "output_paths",
    "resolve_scenario",
    "simulate_flight",
    "write_simulation",
]
