# The vcan rig inside the emulated (TCG) virtme-ng guest that `make test` boots on a host whose
# kernel has no CAN.  Python there runs ~16x slower than on the host, too slow for the real-time
# deadlines, so the whole rig runs in slow motion: same 10 ms control cycles, same frames and
# counters, same closed loop, each cycle spread over time_scale x the wall time.  The guest
# tests check behaviour (states, frames, rejections), never timing.
base: rig-vcan.yaml
realtime:
  time_scale: 8.0
controller:
  # the emulated guest's host can slow it down several-fold for seconds at a time (CI, 2026-12-15:
  # READY cycles taking 10-50 ms plus 30-80 ms of wake latency against the 80 ms slow-motion
  # period, five in a row, FAULT); the overrun guard is the host rig's (5) and not what these
  # behaviour tests check
  max_overruns_in_row: 25
simulation:
  # the same stalls, of the controller's whole process: one of 382 ms of wall time (48 ms of
  # simulated time at x8, 4 expirations slept through) ran the valve driver's 50 ms out in a clean
  # CI run (2026-12-16); the driver then waits, as designed, for a neutral command that a RUNning
  # controller never sends, and the run ended in FAULT (ANG_BUCKET frozen).  At 100 ms (800 ms of
  # wall time) two more CI runs of the same day ended so: a 514 ms cycle and 7 periods slept
  # through left a 713 ms gap between commands on candump, more as the simulator saw it.  The
  # driver timeout is the host rig's to test (tests/faults); here it gets 250 ms, 2 s of wall time,
  # still short of the controller's own status timeout (valve_fb_timeout_s, 0.35 s).
  valve_driver_timeout_s: 0.250
