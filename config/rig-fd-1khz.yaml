# The excavator rig at 1 kHz on the CAN FD message set: one 64-byte SENSORS_FD frame from the
# sensor hub and one 64-byte VALVE_CMD_FD frame from the controller per cycle (classic CAN at
# 250-500 kbit/s cannot carry the 9-frame set at this rate: `firmware-py busload`).
# udp_multicast by default (any host); for vcan0 or a real FD bus add bus.interface=socketcan.
base: excavator.yaml
bus:
  fd: true
controller:
  period_s: 0.001
  sensor_timeout_cycles: 10            # 10 ms of silence, as at 100 Hz with its 3 cycles + margin
  # the time-delay estimate looks 10 ms back, as at 100 Hz: with L = 1 ms (one period) the same
  # gains give a 33 cm tip error in lockstep, with L = 10 ms 6.1 cm (100 Hz: 6.0 cm)
  tde_delay_s: 0.010
simulation:
  ecu_rate_hz: 1000
  sensor_period_s: 0.001
