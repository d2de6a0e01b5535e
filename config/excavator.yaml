# The excavator HIL rig: one file both processes read.  SI units, the unit in every key.
# Plant values start from ../shared/reference/excavator-params.yaml (tags there: S sourced,
# C class value, A assumption); what was added here is marked [A] too.

bus:
  interface: udp_multicast        # socketcan | udp_multicast | virtual
  channel: 239.74.163.2           # multicast group (udp_multicast), vcan0/can0 (socketcan)
  port: 43113                     # udp_multicast only
  receive_buffer_bytes: 4194304   # SO_RCVBUF for udp_multicast (the default holds ~256 frames)
  kernel_filters: false           # socketcan: CAN_RAW_FILTER to our own ids (unknown ids then never reach us)
  own_filter: true                # udp_multicast: the kernel drops our own looped-back datagrams (socket filter)
  fd: false                       # CAN FD: the 64-byte message set (SENSORS_FD, VALVE_CMD_FD) for 500 Hz-1 kHz

machine:
  links:   # planar; com = [along the link, perpendicular (+ CCW)] from the proximal pin
    boom:   {length_m: 5.68, mass_kg: 1400.0, com_m: [2.55, 0.35], izz_com_kg_m2: 4100.0}
    arm:    {length_m: 2.92, mass_kg: 750.0,  com_m: [1.05, 0.15], izz_com_kg_m2: 820.0}
    bucket: {length_m: 1.46, mass_kg: 520.0,  com_m: [0.60, 0.25], izz_com_kg_m2: 120.0}
  cylinders:
    boom:   {count: 2, bore_m: 0.120, rod_m: 0.085, stroke_m: 1.290, min_length_m: 2.00}
    arm:    {count: 1, bore_m: 0.140, rod_m: 0.100, stroke_m: 1.510, min_length_m: 2.20}
    bucket: {count: 1, bore_m: 0.120, rod_m: 0.085, stroke_m: 1.055, min_length_m: 1.60}
  pin_geometry:
    boom:   {A_m: [0.1680, -0.8332], rB_m: 2.75, aB_deg: -10.0}
    arm:    {rC_m: 2.90, aC_deg: 170.0, rD_m: 0.90, aD_deg: 172.0}
    bucket:
      E_base: {r_m: 0.90, a_deg: 53.45}
      K_guide_pivot_m: [2.6133, -0.0304]
      l_guide_KJ_m: 0.745
      l_connect_JN_m: 0.680
      N_on_bucket: {r_m: 0.300, a_deg: 97.41}
      J_branch: upper
  swing: {inertia_kg_m2: 3.0e4, brake_damping_n_m_s: 5.0e6}   # swing is not commanded: brake holds it

hydraulics:
  rho_kg_m3: 860.0
  bulk_modulus_pa: 1.2e9
  tank_pressure_pa: 0.3e6
  pilot_supply_pa: 3.9e6           # pilot pump (PRESS_3 pilot signal)
  orifice_cd: 0.65
  laminar_band_pa: 0.5e6          # p_cr of the regularised orifice (finite slope at dp = 0)
  pump:
    q_max_m3_s: 3.83e-3           # 230 L/min each, two pumps
    q_min_m3_s: 5.0e-4            # 30 L/min standby
    regulator_tau_s: 0.10         # swash-plate lag: with the pump line it gives the ~0.13 s onset
    power_limit_w: 1.0e5
    line_volume_m3: 5.0e-3
    negacon_area_m2: 1.0e-4       # fixed orifice at the end of each centre-bypass line [A]
    control: positive_flow        # positive_flow | negative_flow (see README: negacon limit cycle)
  main_relief_pa: 34.3e6
  port_relief_pa: 39.0e6
  relief_override_pa: 2.0e6
  leak_coeff_m3_s_pa: 2.0e-13     # cross-piston leakage per cylinder [A]
  chamber_dead_volume_m3: {boom: 2.5e-3, arm: 2.5e-3, bucket: 2.0e-3}
  valve:
    overlap_frac: 0.30
    # spool stroke at which the centre bypass is shut, per direction: shut right after the
    # overlap where the stroke must lift a load (so the lag is only the pressure build-up,
    # as in the paper), left open longer where gravity does the work [A]
    bypass_closed_frac:
      boom:   {extend: 0.32, retract: 0.70}
      arm:    {extend: 0.32, retract: 0.32}
      bucket: {extend: 0.32, retract: 0.32}
    bypass_exponent: 1.0          # centre-bypass area ~ (1 - s/closed)^n [A]
    meter_in_max_m2:  {boom: 3.0e-4, arm: 3.0e-4, bucket: 2.2e-4}
    # meter-out notches per port: the port that carries the gravity load when the link is
    # lowered (boom head, arm rod at arm-in from the stretched start) is the restrictive one,
    # so lowering is about as fast as raising rather than free-falling [A]
    meter_out_head_max_m2: {boom: 0.3e-4, arm: 3.0e-4, bucket: 2.5e-4}
    meter_out_rod_max_m2:  {boom: 1.6e-4, arm: 1.5e-4, bucket: 2.5e-4}
    bypass_max_m2: 4.0e-4
    makeup_m2: 2.0e-4
    area_exponent: 1.5            # opening area ~ x^n past the overlap (notched spool) [A]
    boom_confluence_frac: 1.0     # boom-2 section on pump 2 (boom up), area relative to the boom section [A]
    arm_confluence_frac: 0.0      # arm-2 section on pump 1, area relative to the arm section (0 = off) [A]
    arm_confluence_priority_orifice_m2: 2.0e-5   # boom priority: fixed orifice feeding arm-2 (0 = none) [A]
  eppr: {threshold_current_a: 0.20, full_current_a: 0.60, max_pressure_pa: 3.5e6, tau_s: 0.025}
  spool: {crack_pressure_pa: 0.5e6, full_pressure_pa: 3.0e6, natural_freq_rad_s: 62.8, damping: 0.9}

friction:
  coulomb_n:   {boom: 3000.0, arm: 3000.0, bucket: 2000.0}
  static_n:    {boom: 4500.0, arm: 4500.0, bucket: 3000.0}
  viscous_n_s_m: {boom: 8000.0, arm: 6000.0, bucket: 4000.0}
  stribeck_velocity_m_s: 0.01
  tanh_velocity_m_s: 0.002
end_stops: {stiffness_n_m: 2.0e8, damping_n_s_m: 2.0e6}

# Soil under the bucket teeth (section 4.3.2, leveling): a half-space whose surface lies on the
# task line (trajectory start and incline) shifted by surface_offset_m along its normal.  Gravel
# (GP): subgrade modulus ~120 MN/m^3 (Bowles) over a ~1.2 m x 0.04 m lip -> ~5 MN/m; soil-steel
# friction tan(2/3 * 37 deg) ~ 0.5; damping ~0.4 of critical for ~2 t at the tip [A]
ground:
  contact: false
  stiffness_n_m: 5.0e6
  damping_n_s_m: 5.0e4
  friction_coeff: 0.5
  friction_velocity_m_s: 0.005     # tanh regularisation of Coulomb friction along the surface
  surface_offset_m: 0.0

# Gravity identification (firmware-py identify): static no-load poses after the line's start pose,
# reached by smooth joint moves and settled under control; then the valves go neutral and the
# readings are averaged over the last sample_s of that hold.  Poses stay
# within 10-90 % of every cylinder stroke and keep the teeth above the ground.
identification:
  poses_deg:
    - [20.0, -70.0, -60.0]
    - [40.0, -60.0, -100.0]
    - [35.0, -95.0, -30.0]
    - [25.0, -120.0, -70.0]
    - [15.0, -85.0, -110.0]
    - [38.0, -75.0, -15.0]
    - [28.0, -130.0, -100.0]
    # the boom low and the front folded (teeth ~0.5 m above the line's ground): boom angles of
    # -5..40 deg tell Q1's sine from P1's cosine, which 15..40 deg barely does
    - [-5.0, -125.0, -115.0]
    - [0.0, -120.0, -110.0]
    - [5.0, -110.0, -115.0]
    - [10.0, -95.0, -115.0]
  move_s: 3.0
  settle_s: 1.5                    # closed-loop hold before the valves go neutral
  hold_s: 8.0                      # valves neutral
  sample_s: 5.0                    # the last 5 s: the boom bounces on its oil columns for 1-3 s first
  cond_limit: 1000.0
  pressure_full_scale_pa: 6.0e7    # transducer range: a reading at or above it is saturated
  # identify each cylinder's seal drag on the leakage creep of the hold with the groups (without
  # it the drag biases the arm's torque by 100-300 N m: Q2 10 % off; firmware_py/ident/gravity.py)
  creep_drag: true
  # Payload tracking in slow motion (firmware-py identify --recursive; firmware_py/ident/payload.py):
  # RLS with forgetting on the torques in motion, for the payload's mass and centre in the bucket
  # and each seal's friction, on top of the groups identified above
  recursive:
    online: false                  # true: the controller runs the tracker every RUN cycle (/ctrl/payload),
                                   # starting from controller.load_ff.gravity_groups / groups_file
    memory_s: 1.5                  # forgetting factor 1 - period / memory, per sample, at a start or reset;
    memory_max_s: 10.0             # the memory then grows by a second a second up to this (README)
    filter_hz: 0.4                 # both sides low-passed: the oil columns ring at a few hertz
    friction_speed_m_s: 0.005      # tanh width of the Coulomb friction column
    torque_noise_nm: [200.0, 200.0, 60.0]   # expected residual per joint: the equations' weights
    warmup_s: 1.0                  # after a (re)start, before the filtered values are used
    model_refresh_s: 0.1           # front model rebuilt with the payload estimate this often
    prior_mass_std_kg: 3000.0
    prior_moment_std_kg_m: 3000.0
    prior_coulomb_std_n: 1.0e4
    prior_viscous_std_n_s_m: 1.0e5
    # a payload step shows as a priori errors far above torque_noise_nm: after reset_after_s of
    # them the payload's covariance returns to the prior, again while they last, at most once per
    # reset_holdoff_s
    reset_sigma: 10.0
    reset_after_s: 0.2
    reset_holdoff_s: 2.0
    tolerance: 0.03                # converged: every group within 3 % of the plant's and staying
    change_at_s: 12.0              # --recursive: the bucket is loaded this far into the motion
    change_variant: payload_1500kg # with this plant variant's payload
    motion:                        # firmware_py/trajectory/excitation.py; within 10-90 % of each stroke
      shift_deg: [6.0, -23.0, 11.0]        # centre pose, from the line's start pose
      amplitude_deg: [7.0, 14.0, 34.0]
      period_s: [12.0, 10.0, 8.0]
      move_s: 4.0
      ramp_s: 2.0
      duration_s: 30.0

# Digging pass for the compensation experiment (paper 003, Fig. 5): teeth waypoints
# [t_s, x_m, y_m, bucket attitude_deg, swing_deg]: lower into the soil, drag towards the machine,
# curl, lift while swinging to the truck, dump, swing back.  Boom and swing rise then fall, arm and
# bucket fall then rise, as in the paper's joint plans.
digging:
  waypoints:
    - [0.0, 7.6, -1.95, -100.0, 0.0]
    - [3.0, 7.2, -2.5, -110.0, 0.0]
    - [8.0, 5.6, -2.7, -130.0, 0.0]
    - [11.0, 5.0, -2.3, -155.0, 0.0]
    - [15.0, 5.4, 0.0, -150.0, 60.0]
    - [17.0, 6.0, 0.8, -110.0, 90.0]
    - [22.0, 7.6, -1.2, -100.0, 0.0]

# Fault scenario for the simulator (sim_hil/faults.py): e.g.
#   - {kind: drop, message: ANG_BOOM, at_s: 4.0, duration_s: 0.5}
faults: []

# Named plant variations (--plant-variant); the controller's gains stay as they are.
plant_variants:
  payload_1500kg:        # 1.5 t of gravel in the bucket, centre at [0.80, 0.35] m, 0.8 x 0.6 m block:
    machine.links.bucket.mass_kg: 2020.0          # 520 + 1500
    machine.links.bucket.com_m: [0.7485, 0.3243]  # combined centre of mass
    machine.links.bucket.izz_com_kg_m2: 264.3     # parallel-axis sum about the combined centre
  links_plus_30pct:
    machine.links.boom.mass_kg: 1820.0
    machine.links.boom.izz_com_kg_m2: 5330.0
    machine.links.arm.mass_kg: 975.0
    machine.links.arm.izz_com_kg_m2: 1066.0
    machine.links.bucket.mass_kg: 676.0
    machine.links.bucket.izz_com_kg_m2: 156.0
  friction_x2:
    friction.coulomb_n: {boom: 6000.0, arm: 6000.0, bucket: 4000.0}
    friction.static_n: {boom: 9000.0, arm: 9000.0, bucket: 6000.0}
    friction.viscous_n_s_m: {boom: 16000.0, arm: 12000.0, bucket: 8000.0}
  pump_minus_20pct:
    hydraulics.pump.q_max_m3_s: 3.064e-3          # 0.8 x 230 L/min
    hydraulics.pump.power_limit_w: 8.0e4

# Machines for paper 003's experiment (firmware-py experiment excavator-compensation --machine NAME).
# Unlike a plant variant, a machine changes the plant and the controller's copy of its datasheet
# together: the controller is told what valve block it drives; its gains stay as they are.
machines:
  open_centre:         # every section's centre bypass open to 0.9 of the stroke (open-centre metering)
    hydraulics.valve.bypass_closed_frac: &oc_bypass
      boom:   {extend: 0.9, retract: 0.9}
      arm:    {extend: 0.9, retract: 0.9}
      bucket: {extend: 0.9, retract: 0.9}
    controller.load_ff.open_centre.bypass_closed_frac: *oc_bypass
    controller.load_ff.open_centre.enabled: true
    # the conventional baseline commissioned on this machine before any compensation: of 36 gain
    # sets, the smallest tooth-tip error without the load feed-forward (python -m rig.commission_pid)
    controller.pid: &oc_pid
      boom:   {kp: 9.0, ki: 8.0, kd: 0.6}
      arm:    {kp: 9.0, ki: 8.0, kd: 0.6}
      bucket: {kp: 9.0, ki: 8.0, kd: 0.6}
  open_centre_negative_flow:    # the same block with negative-flow (negacon) pump control
    hydraulics.valve.bypass_closed_frac: *oc_bypass
    hydraulics.pump.control: negative_flow
    controller.load_ff.open_centre.bypass_closed_frac: *oc_bypass
    controller.load_ff.open_centre.pump_control: negative_flow
    controller.load_ff.open_centre.enabled: true
    controller.pid: *oc_pid       # its own commissioning chose the same gains

# Protocols for the straight-line grid (firmware-py experiment excavator-straight-line --protocol
# NAME): the same three laws under another set of controller settings, so the comparison can be
# run the paper's way too.  A protocol changes controller keys only, never the plant or the task.
protocols:
  # the paper's laws with only the paper's compensators (Eqs. 25-26): no flow feed-forward.  The
  # pressure damping stays (beyond the paper; without it the gain search stalled near 8 cm).
  # Gains: the best of a 400-evaluation search of TDCSA-ISS under this protocol, from the
  # configured gains (rig/tune_starts/paper-protocol-20261214.json)
  paper_compensators:
    controller.load_ff.mode: "off"
    controller.boom.mbar_s2_m: 0.023864
    controller.boom.omega_rad_s: 5.786003
    controller.boom.kw: 0.0004
    controller.boom.phi: 0.014619
    controller.boom.deadzone: 0.258154
    controller.boom.lag_comp: 0.027379
    controller.boom.pressure_damping: 0.052128
    controller.arm.mbar_s2_m: 0.013411
    controller.arm.omega_rad_s: 3.144133
    controller.arm.kw: 0.026438
    controller.arm.phi: 1.461061
    controller.arm.deadzone: 0.171564
    controller.arm.lag_comp: 0.090816
    controller.arm.pressure_damping: 0.008918
    controller.bucket.mbar_s2_m: 0.011017
    controller.bucket.omega_rad_s: 5.667729
    controller.bucket.kw: 0.006564
    controller.bucket.phi: 0.293947
    controller.bucket.deadzone: 0.318034
    controller.bucket.pressure_damping: 0.004709

sensors:
  seed: 20021
  resolver_resolution_deg: 0.0055      # 16-bit resolver (360/65536)
  resolver_noise_deg: 0.003
  rate_noise_deg_s: 0.05               # rate output of the resolver's tracking converter
  rate_filter_tau_s: 0.004
  pressure_noise_pa: 5.0e4             # 0.5 bar

simulation:
  plant_rate_hz: 2000                  # RK4 step 0.5 ms (integration error: see README)
  ecu_rate_hz: 500                     # command intake and plant stepping granularity
  sensor_period_s: 0.010
  feedback_period_s: 0.100
  heartbeat_period_s: 0.100
  duration_s: 0.0                      # 0 = run until SIGTERM
  # the driver zeroes every coil on its own after this long without a command, and disarms.  The
  # message set allows a command every 10-40 ms (shared/reference/can-bus.md), so 100 ms is 2.5 of
  # the slowest periods.  It was 50 ms, which this VM's stalls of the controller (40-110 ms, a few
  # an hour, more under load) ran out in CI once the controller faulted on the driver's status
  valve_driver_timeout_s: 0.100
  # the simulator is the rig's real-time plant: at 1 kHz with a loaded machine it needs its own
  # SCHED_FIFO priority (below the controller's) and CPU, or its sensor frames come late
  sched_fifo_priority: 0               # 0 = normal scheduling
  cpu: -1                              # pin (with SCHED_FIFO only); -1 = off
  initial_pose: start_of_line          # start_of_line | joints
  initial_joints_deg: [20.0, -90.0, -60.0]
  scenario_id: 1
  fault_control_port: 0           # UDP on 127.0.0.1 for runtime fault injection (JSON); 0 = off
  # the rig's hand on the plant: this plant variant (e.g. payload_1500kg) applied this long after
  # the controller's heartbeat first says RUN; none = never (firmware-py identify --hil --recursive)
  plant_change_variant: none
  plant_change_after_run_s: 12.0

trajectory:
  start_tip_m: [7.6, -1.95]
  incline_deg: 0.0
  distance_m: 4.0
  duration_s: 8.0
  ramp_s: 1.0                          # raised-cosine speed ramps; peak 0.571 m/s
  bucket_attitude_deg: -100.0
  hold_after_s: 1.0
  # what the controller flies: line | identification_poses (firmware-py identify --hil) |
  # slow_motion (identify --hil --recursive); firmware_py/trajectory/tasks.py
  task: line

controller:
  period_s: 0.010
  law: tdcsa_iss
  # gains (Eq. 30: Kv = 2 zeta omega, Kp = omega^2) and compensators per axis, chosen by a search
  # (python -m rig.tune --ff --contact free,contact --phases 0.002,0.005,0.008) minimising the
  # worst-case tip error over the inclines, free and on the ground, and timer phases, plus a
  # chatter penalty (README, Results).  mbar in s^2/m (u is the spool command, -1..1); kw and
  # deadzone in spool fraction; phi in m/s (the units of the sliding variable); pressure_damping
  # in spool fraction per MPa of high-passed load pressure (beyond the paper: damps the boom's
  # bounce on its oil columns).
  boom:   {mbar_s2_m: 0.021582, omega_rad_s: 4.875748, zeta: 1.0, kw: 0.000433, phi: 0.018698, deadzone: 0.277343, lag_comp: 0.034549, pressure_damping: 0.049359}
  arm:    {mbar_s2_m: 0.012717, omega_rad_s: 3.905159, zeta: 1.0, kw: 0.026818, phi: 1.424927, deadzone: 0.160968, lag_comp: 0.062277, pressure_damping: 0.046791}
  bucket: {mbar_s2_m: 0.010886, omega_rad_s: 4.855514, zeta: 1.0, kw: 0.00649, phi: 0.270959, deadzone: 0.322045, lag_comp: 0, pressure_damping: 0.00368}
  # the conventional baseline of the compensation experiment (law: pid): spool fraction per m,
  # per m s, per m/s of piston error
  pid:
    boom:   {kp: 6.0, ki: 4.0, kd: 0.0}
    arm:    {kp: 6.0, ki: 4.0, kd: 0.0}
    bucket: {kp: 6.0, ki: 4.0, kd: 0.0}
  # flow feed-forward (firmware_py/control/load_ff.py; beyond paper 000, the same for all three
  # laws): off | velocity (pump map only) | model
  # (identified gravity + inertia + centripetal forces pick and size the metering edge).  The
  # valve and pump figures are the controller's copy of the datasheet.
  load_ff:
    mode: velocity
    gravity_groups: {}
    groups_file: ""
    meter_out_head_max_m2: {boom: 0.3e-4, arm: 3.0e-4, bucket: 2.5e-4}
    meter_out_rod_max_m2: {boom: 1.6e-4, arm: 1.5e-4, bucket: 2.5e-4}
    pumps_extending: {boom: 2, arm: 1, bucket: 1}      # boom up takes both pumps (confluence)
    pump_q_max_m3_s: 3.83e-3
    orifice_k: 0.0313                                  # Cd sqrt(2 / rho)
    tank_pressure_pa: 0.3e6
    area_exponent: 1.5
    lead_s: 0.105727                                   # preview of the planned speed [s]
    share_pump2: 0.0                                   # boom-2's opening credited to the arm (0 = off)
    # share of the mapped opening fed forward (found with the gains): the boom's ~2 is the one-pump
    # map, since the arm takes pump 2 away from boom-2 during arm-in; the arm's ~0.6 because arm-in
    # from the stretched start is partly gravity-fed
    gain: {boom: 1.938084, arm: 0.557044, bucket: 0.051313}
    # the valve block's centre bypass (control/open_centre.py).  Off: the map above takes the
    # pump's whole flow to reach the cylinder, as it does on this machine, whose bypass shuts
    # just past the overlap.  On: the opening solves the split between bypass and meter-in at the
    # planned load pressure (an open-centre block: `machines` above)
    open_centre:
      enabled: false
      meter_in_max_m2: {boom: 3.0e-4, arm: 3.0e-4, bucket: 2.2e-4}
      bypass_max_m2: 4.0e-4
      bypass_closed_frac:
        boom:   {extend: 0.32, retract: 0.70}
        arm:    {extend: 0.32, retract: 0.32}
        bucket: {extend: 0.32, retract: 0.32}
      bypass_exponent: 1.0
      negacon_area_m2: 1.0e-4
      overlap_frac: 0.30
      pump_q_min_m3_s: 5.0e-4
      pump_power_limit_w: 1.0e5
      pump_control: positive_flow                      # positive_flow | negative_flow
      boom_confluence_frac: 1.0
      relief_pa: 34.3e6
      laminar_band_pa: 0.5e6                           # the orifices' turbulent-to-linear transition
  pressure_damping_hz: 1.193863       # high-pass corner of the load-pressure feedback (compensators.PressureDamping)
  deadzone_band: 0.003813              # desired piston speed (m/s) over which the dead-zone step is blended in
  lag_comp_release_m_s: 0.005532       # piston speed at which the link counts as moving
  lag_comp_decay_s: 0.148204
  lag_comp_release: speed              # speed | pressure (pump above the loaded chamber + margin)
  lag_comp_pressure_margin_pa: 1.0e6
  accel_filter_hz: 34.540932           # low-pass on the differentiated piston velocity (TDE)
  tde_delay_s: 0.0                     # the time delay L of the estimate; 0 = one control period
  max_current_ma: 700.0
  spool_map: {crack_current_ma: 257.1, full_stroke_current_ma: 542.9}
  start_tolerance_m: 0.05
  sensor_timeout_cycles: 3             # a resolver frame missing for more cycles -> FAULT
  stuck_sensor_s: 0.2                  # a resolver frozen this long while its valve is open -> FAULT
  ready_hold_s: 0.5                    # sensors live this long before the run starts
  # the valve driver's status (VALVE_FB_1/2, every 100 ms): the run starts only once both coil
  # groups report armed, at most this long after the ready hold, else FAULT
  valve_arm_timeout_s: 1.0
  # in RUN a group's status missing this long, or reporting a command timeout or not armed -> FAULT
  valve_fb_timeout_s: 0.35
  exit_on_done: true
  max_overruns_in_row: 5
  # the RUN step and the receiver compiled with numba (firmware_py/control/run_step.py,
  # drivers/can/fast_receiver.py), bit-identical to the pure classes and the reference receiver
  # they stand for; false runs those in the interpreter (slower, same outputs)
  compiled_step: true

realtime:
  sched_fifo_priority: 0               # 0 = normal scheduling; 1..99 = SCHED_FIFO
  cpu: -1                              # pin to this CPU (only together with SCHED_FIFO); -1 = off
  gc_freeze: true
  # automatic garbage collection off; the loop collects after each cycle's outputs are sent and
  # its records queued (young generation every cycle, all generations every 1000), so a
  # collection never lands between the wake-up and the valve command (drivers/timing.py)
  gc_scheduled: true
  mlockall: false
  cpu_dma_latency_zero: false
  # wall seconds per simulated second, read by both processes: 1 = real time (production);
  # > 1 runs the whole rig in slow motion (same cycles, same frames, same results) on a host
  # too slow for real time, such as the emulated vcan guest (config/rig-vcan-guest.yaml)
  time_scale: 1.0
  # wake this long before each release and rehearse the cycle on scratch data (the compiled
  # kernels, the frame packing), so the real cycle runs on warm caches; 0 = off.  Less than half
  # the period.  See drivers/timing.py (CycleWaiter) and the README's performance section.
  prewarm_us: 300

logging:
  directory: logs
  flush_period_s: 0.1
  queue_records: 20000
  enabled: true                        # false only to measure the logger's cost (make bench): no MCAP then
  # a run's log cut into parts of about this size (each a whole MCAP file), and the directory's
  # run logs kept under a total, the oldest deleted first (0: one file / keep all).  A daemon held
  # safe after an unclean restart logs ~62 kB/s; the systemd units set a total for /var/log.
  max_file_mb: 256
  keep_total_mb: 0
