import pytest

from sim_hil.ecu.excavator_can import ValveDriver

MS = 1_000_000


def test_driver_needs_a_neutral_command_to_arm_and_times_out_on_its_own():
    d = ValveDriver(timeout_ns=50 * MS)
    d.command(0, (400.0, 0.0, 0.0), 0xA, 0)            # not armed yet: ignored
    assert d.coil_currents_a(1 * MS)[0] == 0.0
    d.command(0, (0.0, 0.0, 0.0), 0xA, 10 * MS)         # neutral + energise arms it
    d.command(0, (400.0, 0.0, 0.0), 0xA, 20 * MS)
    assert d.coil_currents_a(25 * MS)[0] == pytest.approx(0.4)
    assert d.coil_currents_a(70 * MS)[0] == pytest.approx(0.4)       # 50 ms after the last command: still fine
    assert d.coil_currents_a(71 * MS)[0] == 0.0        # timeout: coils to 0 mA by itself
    assert d.timed_out[0] and not d.armed[0] and d.timeouts == 1
    d.command(0, (400.0, 0.0, 0.0), 0xA, 80 * MS)       # commands resume: still needs neutral first
    assert d.coil_currents_a(81 * MS)[0] == 0.0
    assert d.timed_out[0]                               # and the status still says why
    d.command(0, (0.0, 0.0, 0.0), 0, 90 * MS)           # disable keeps it disarmed
    d.command(0, (400.0, 0.0, 0.0), 0xA, 100 * MS)
    assert d.coil_currents_a(101 * MS)[0] == 0.0 and d.timed_out[0]
    d.command(0, (0.0, 0.0, 0.0), 0xA, 110 * MS)        # the neutral re-arm clears it
    assert d.armed[0] and not d.timed_out[0] and d.timeouts == 1


def test_driver_limits_current():
    d = ValveDriver(timeout_ns=50 * MS, max_current_ma=700.0)
    d.command(1, (0.0, 0.0, 0.0), 0xA, 0)
    d.command(1, (0.0, 900.0, 0.0), 0xA, 1 * MS)
    assert d.coil_currents_a(2 * MS)[4] == pytest.approx(0.7)


def test_a_driver_timeout_is_explained_only_by_a_gap_in_the_controllers_commands():
    """firmware_py.analysis.attribute_timeouts on hand-made logs: 100 Hz commands, 50 ms timeout."""
    from firmware_py.analysis import attribute_timeouts
    ms = 1_000_000

    def commands(missing):                       # every 10 ms over 1 s, less the missing ones
        return [k * 10 * ms for k in range(100) if k * 10 not in missing]

    def driver(timed_out_at):                    # a record every 20 ms, both coils
        return [(t * ms, [t in timed_out_at] * 2) for t in range(0, 1000, 20)]

    stall = commands(range(400, 460, 10))        # 390 -> 460 ms: a 70 ms gap
    assert attribute_timeouts(stall, driver({440, 460}), 0.050, 0.010) == (1, 2, 0, 0)  # explained
    assert attribute_timeouts(commands(()), driver({440, 460}), 0.050, 0.010) == (0, 2, 1, 0)  # no stall
    assert attribute_timeouts(stall, driver({800}), 0.050, 0.010) == (1, 2, 1, 0)  # long after it
    short = commands((400, 410))                 # 390 -> 420 ms: 30 ms, under timeout - period
    assert attribute_timeouts(short, driver({440}), 0.050, 0.010) == (0, 2, 1, 0)


def test_silence_where_a_log_lost_parts_is_neither_a_stall_nor_a_fault():
    """The log budget deleted a middle part: the command log's gap there is the log's, so it
    explains nothing, and a timeout first seen in or just after the lost span is counted apart."""
    from firmware_py.analysis import attribute_timeouts
    ms = 1_000_000
    cmds = [k * 10 * ms for k in range(100) if not 40 <= k < 46]       # 390 -> 460 ms missing
    drv = [(t * ms, [t in {440, 460}] * 2) for t in range(0, 1000, 20)]
    lost_fw = [(390 * ms, 460 * ms)]                                   # the controller's log lost it
    assert attribute_timeouts(cmds, drv, 0.050, 0.010, unlogged_ns=lost_fw) == (0, 2, 0, 1)
    later = [(t * ms, [t == 800] * 2) for t in range(0, 1000, 20)]
    lost_sim = [(600 * ms, 800 * ms)]                                  # the simulator's log lost it
    assert attribute_timeouts(cmds, later, 0.050, 0.010, unlogged_ns=lost_sim) == (1, 2, 0, 1)
    elsewhere = [(700 * ms, 900 * ms)]                                 # a lost span explains only itself
    full = [k * 10 * ms for k in range(100)]
    assert attribute_timeouts(full, drv, 0.050, 0.010, unlogged_ns=elsewhere) == (0, 2, 1, 0)
    assert attribute_timeouts(full, drv, 0.050, 0.010, unlogged_ns=[(None, 500 * ms)]) == (0, 2, 1, 0)
