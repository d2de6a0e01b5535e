# Two aerial manipulators (Wu, Wang et al. 2026): virtual PX4 vehicles and the collaborative
# controller.  SI units, the unit in every key.  Values tagged [S] come from the paper (Table 1),
# [A] are assumptions for a 600 mm, 15-inch-propeller X quadrotor.
link:
  host: 127.0.0.1                 # bind loopback only (a wildcard such as 0.0.0.0 is refused)
  # another address needs signing on (below) or this explicit choice to take unsigned traffic from that network
  allow_unsigned_beyond_loopback: false
  vehicle_base_port: 14580        # PX4 SITL: vehicle i listens on 14580+i ...
  client_base_port: 14540         # ... and talks to its offboard client on 14540+i
  # SO_RCVBUF of every link socket, both sides (the kernel doubles it; a small datagram on loopback
  # takes ~830 bytes of that).  A vehicle sends its client ~300 datagrams/s: the kernel's default
  # (212992 bytes, ~256 datagrams) is full after a 0.85 s stall of the controller, and what comes
  # next -- the newest telemetry -- is dropped, so the controller wakes to samples judged stale.
  # 524288 holds ~1260 (4 s, past the vehicles' 1 s COM_OF_LOSS_T).
  receive_buffer_bytes: 524288
  # MAVLink 2 signing (both sides), the key from one of two places, '' in both: off.
  # signing_key_file: a file readable by its owner only, 64 hex digits or 32 raw bytes; a relative
  # name is a systemd credential (LoadCredential=NAME:/etc/...) when the service manager gave any.
  # signing_key_hex: the key itself, 64 hex digits (for tests; the logs redact it).
  signing_key_file: ""
  signing_key_hex: ""

vehicles:
  - {mass_kg: 3.75, start_ned_m: [0.0, 0.0, 0.0]}     # [S] Table 1, aerial manipulator 1
  - {mass_kg: 3.67, start_ned_m: [0.0, 1.5, 0.0]}     # [S] Table 1, aerial manipulator 2

airframe:
  wheelbase_m: 0.600              # [S]
  inertia_kg_m2: [0.060, 0.060, 0.110]   # [A] 3.7 kg, 600 mm X frame
  thrust_coeff: 2.55e-5           # [A] c_T, N/(rad/s)^2: 15-inch propeller, ~9 N per motor at hover
  torque_coeff: 4.1e-7            # [A] c_M, N m/(rad/s)^2 (~0.016 m x c_T)
  motor_tau_s: 0.03               # [A] motor speed lag
  thrust_to_weight: 2.0           # [A] sets the motors' top speed; hover thrust = 1/T:W = 0.5 (MPC_THR_HOVER)
  drag_n_s_m: 0.25                # [A] linear air drag
  arm:
    mass_kg: 0.35                 # [A] moving part of the 420 mm cable-driven arm [S: length]
    rest_body_m: [0.05, 0.0, 0.20]
    swing: false                  # Experiment 2 swings it
    swing_amplitude_m: [0.15, 0.0, 0.08]
    swing_period_s: 2.0

environment:
  seed: 2026
  wind_mean_n: [0.0, 0.0, 0.0]
  wind_gust_n: 0.3                # standard deviation of the gust force (Ornstein-Uhlenbeck, 1 s)
  # [A] the error of what each vehicle reports (LOCAL_POSITION_NED etc.): a GPS-aided EKF's, the
  # paper's vehicles fly on GPS.  Slow: a wandering velocity error integrated into the position
  # and pulled back by the fixes; fast: a little white noise (sim_hil/multicopter/estimator.py).
  nav_error:
    velocity_drift_m_s: 0.02
    velocity_drift_tau_s: 1.0
    position_pull_tau_s: 5.0
    position_white_m: 0.0002
    velocity_white_m_s: 0.005

simulation:
  physics_rate_hz: 1000
  control_rate_hz: 250            # the PX4-like attitude/rate loop inside each vehicle
  # PX4 parameter overrides, e.g. {COM_OF_LOSS_T: 0.5}.  [A] The paper does not give its vehicles'
  # PX4 tuning; its Table 2 gains were tuned on them, and they need an attitude loop faster than
  # PX4's default MC_ROLL_P / MC_PITCH_P = 6.5 (time constant ~0.15 s): with 6.5 the NTSM of Table 2
  # falls into a 0.5 Hz limit cycle of 40-50 cm here, with 12 (PX4's documented maximum, ~0.08 s)
  # it flies within 27 cm (README, Aerial manipulators).  controller.attitude_lead_s takes the
  # lag out instead, on the default 6.5.
  px4_params: {MC_ROLL_P: 12.0, MC_PITCH_P: 12.0}

logging:
  directory: logs
  flush_period_s: 0.1
  queue_records: 200000
  # a run's log cut into parts of about this size (each a whole MCAP file), and the directory's
  # run logs kept under a total, the oldest deleted first (0: one file / keep all).  A daemon held
  # safe after an unclean restart logs ~62 kB/s; the systemd units set a total for /var/log.
  max_file_mb: 256
  keep_total_mb: 0

# The collaborative controller (firmware side): 20 ms loop, L = 20 ms, phi = I (section 4), the
# gains of Table 2 per vehicle [S]; the TDE-PID baseline of Table 2 [S].
controller:
  period_s: 0.020
  # LOCAL_POSITION_NED older than this -> stop streaming, ask for Hold, FAULT.  The reference's
  # 3 x nominal period (30 ms at 100 Hz) is below the scheduling stalls this VM shows (cyclictest
  # max ~40 ms), which would end healthy flights; 10 loop periods it is.
  telemetry_stale_s: 0.2
  # this many loop overruns in a row (cycles that woke past a release or ran past the period) ->
  # every vehicle FAULT, asked to Hold, the loop ends and stops petting systemd's watchdog
  # (reliability row 11).  One stall of the process is one overrun, however long, and is ridden
  # out; a loop that stays late for 10 cycles (0.2 s, as long as telemetry may go stale) is not.
  max_overruns_in_row: 10
  dcc_phi: 1.0
  nominal_mass_kg: [3.75, 3.67]
  hover_thrust: 0.5               # PX4's MPC_THR_HOVER: thrust = hover * |f| / (m g)
  tilt_max_deg: 35.0
  ntsm:
    - {mbar: [0.16, 0.16, 0.36], alpha: [2.0, 2.0, 2.0], beta: [1.2, 1.2, 1.2], gamma: [0.6, 0.6, 0.6],
       sigma1: [1.6, 1.6, 4.0], sigma2: [6.4, 6.4, 8.0]}
    - {mbar: [0.14, 0.14, 0.32], alpha: [2.0, 2.0, 2.0], beta: [1.2, 1.2, 1.2], gamma: [0.6, 0.6, 0.6],
       sigma1: [1.5, 1.5, 4.0], sigma2: [6.0, 6.0, 8.0]}
  pid:
    - {mbar: [0.12, 0.12, 0.1], kp: [3.0, 3.0, 5.0], ki: [0.4, 0.4, 2.0], kd: [0.2, 0.2, 0.0]}
    - {mbar: [0.095, 0.095, 0.1], kp: [1.8, 1.8, 4.0], ki: [0.4, 0.4, 2.0], kd: [0.2, 0.2, 0.0]}
  # the TDE-PID's equation, which the paper does not give: velocity (PX4's velocity loop, whose
  # default gains vehicle 2's are exactly: P on the velocity error, I its integral, D its
  # derivative) | position (the textbook acceleration-level PID on the position error, which with
  # kd = 0 on z cannot be stable).  firmware_py/aerial/laws.py, TdePid.
  pid_form: velocity
  # bring each vehicle's newest LOCAL_POSITION_NED to the cycle's time before the law sees it
  # (its age from the vehicle's time_boot_ms, the vehicle's clock mapped to ours by the smallest
  # arrival - stamp).  An unsynchronised 20 ms loop reads samples 0-10 ms old; uncompensated,
  # every 4 ms of age costs NTSM about a sixth more IAE (README, Aerial manipulators).
  extrapolate_telemetry: true
  # [A] beyond the paper: a lead on the attitude setpoint, roll + (lead / T) (roll - previous roll),
  # that makes up for the vehicle's attitude loop (a first-order lag of 1 / MC_ROLL_P seconds).
  # 0 = off (the paper's controller), a number of seconds, or from_vehicle: 1 / MC_ROLL_P and
  # 1 / MC_PITCH_P read from each vehicle (PARAM_REQUEST_READ) before arming.  With it NTSM flies on
  # PX4's default MC_ROLL_P = 6.5, but the deviation coupling no longer helps (README).
  attitude_lead_s: 0.0

# Link faults of the virtual vehicles (sim_hil/multicopter/faults.py), e.g.
#   - {kind: telemetry_drop, vehicle: 0, at_s: 12.0, duration_s: 1.0, message: LOCAL_POSITION_NED}
#   - {kind: inbound_drop, vehicle: 1, at_s: 12.0, duration_s: 3.0}
#   - {kind: garbage, vehicle: 0, at_s: 12.0, duration_s: 2.0}
#   - {kind: nan_position, vehicle: 0, at_s: 12.0, duration_s: 0.1}
faults: []
