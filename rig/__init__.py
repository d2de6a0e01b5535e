"""The test rig: composes the controller (firmware_py) and the plant (sim_hil) in one process.

Neither of those packages imports this one (tests/unit/test_architecture.py); only the command
line front doors reach it, for lockstep experiments and tuning.
"""
