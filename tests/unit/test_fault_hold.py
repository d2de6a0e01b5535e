"""The offboard client's FAULT reaction on a lossy link: the Hold request it sends when it faults
is re-sent every 0.1 s, five times at most, until the vehicle answers (COMMAND_ACK of
DO_SET_MODE, any result, or a heartbeat in Hold).  Messages are packed by a vehicle-side
MAVLink and parsed back, as the client receives them; the expected sequence is by hand."""
import pytest
from pymavlink.dialects.v20 import common as mav

from firmware_py.aerial.offboard import HOLD_MODE, OFFBOARD_MODE, OffboardClient

PERIOD_S = 0.02
_tx = mav.MAVLink(None, srcSystem=1, srcComponent=1)
_rx = mav.MAVLink(None)


def _msg(encoded):
    return _rx.parse_buffer(encoded.pack(_tx))[0]


def _heartbeat(custom_mode, armed=True):
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return _msg(_tx.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base, custom_mode, 4))


def _ack(command, result):
    return _msg(_tx.command_ack_encode(command, result))


def _position(t):
    return _msg(_tx.local_position_ned_encode(int(t * 1000), 0.0, 0.0, -2.0, 0.0, 0.0, 0.0))


def _holds(msgs):
    return [m for m in msgs if m.get_type() == "COMMAND_LONG" and m.command == mav.MAV_CMD_DO_SET_MODE
            and (m.param2, m.param3) == (4.0, 3.0)]


def _param_value(name, value):
    return _msg(_tx.param_value_encode(name.encode(), value, mav.MAV_PARAM_TYPE_REAL32, 1, 0))


def _flying_client(vehicle_params=None):
    """A client brought to FLYING the way a vehicle would: heartbeat, telemetry, two accepted
    commands; vehicle_params: what the vehicle answers to the client's PARAM_REQUEST_READs."""
    vehicle_params = vehicle_params or {}
    c = OffboardClient(1, stale_s=0.2, prestream_s=0.1, params_wanted={n: (0.04, 60.0) for n in vehicle_params})
    t = 0.0
    c.receive(_heartbeat(0, armed=False), t)
    for _ in range(200):
        c.receive(_position(t), t)
        out = c.step(t, c.position_setpoint((0.0, 0.0, -2.0)))
        for m in out:
            if m.get_type() == "PARAM_REQUEST_READ":
                c.receive(_param_value(m.param_id, vehicle_params[m.param_id]), t)
            elif m.get_type() == "COMMAND_LONG" and m.command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
                c.receive(_ack(m.command, mav.MAV_RESULT_ACCEPTED), t)
            elif m.get_type() == "COMMAND_LONG" and m.command == mav.MAV_CMD_DO_SET_MODE:
                c.receive(_ack(m.command, mav.MAV_RESULT_ACCEPTED), t)
                c.receive(_heartbeat(OFFBOARD_MODE), t)
        if c.state == "FLYING":
            return c, t
        t += PERIOD_S
    raise AssertionError(f"never FLYING: {c.events}")


def _cut_telemetry(c, t0):
    """No telemetry from t0 on: step every period until the FAULT; returns (t, its messages)."""
    t = t0
    while c.state != "FAULT":
        t += PERIOD_S
        out = c.step(t, c.position_setpoint((0.0, 0.0, -2.0)))
        assert t - t0 < 1.0, c.events
    assert c.reason == "vehicle telemetry stale"
    return t, out


def test_a_fault_with_no_answer_asks_for_hold_five_times_a_tenth_of_a_second_apart():
    c, t = _flying_client()
    t, out = _cut_telemetry(c, t)
    sent = [t] if _holds(out) else []
    assert sent and len(out) == 1                 # the setpoint stream stopped with the FAULT
    # the loop ends on a FAULT: the controller's stop sequence calls stop() every period
    for k in range(1, 60):
        tk = t + k * PERIOD_S
        if _holds(c.stop(tk)):
            sent.append(tk)
    gaps = [b - a for a, b in zip(sent, sent[1:])]
    assert len(sent) == 5, sent
    assert all(0.1 - 1e-9 <= g < 0.1 + PERIOD_S for g in gaps), gaps
    assert c.state == "FAULT" and c.reason == "vehicle telemetry stale" and not c.hold_unanswered


@pytest.mark.parametrize("answer, expected", [
    (lambda: _ack(mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_ACCEPTED), mav.MAV_RESULT_ACCEPTED),
    (lambda: _ack(mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_DENIED), mav.MAV_RESULT_DENIED),
    (lambda: _heartbeat(HOLD_MODE), "heartbeat")], ids=["accepted", "denied", "hold-heartbeat"])
def test_an_answer_to_the_faults_hold_request_ends_the_requests(answer, expected):
    c, t = _flying_client()
    t, out = _cut_telemetry(c, t)
    assert len(_holds(out)) == 1
    assert len(_holds(c.stop(t + 0.1))) == 1 and c.hold_unanswered       # the second request went out
    c.receive(answer(), t + 0.11)
    assert not c.hold_unanswered and c.fault_hold_answer == expected
    assert all(not _holds(c.stop(t + 0.12 + k * PERIOD_S)) for k in range(30))
    # the answer does not turn the FAULT into something else, a refusal included
    assert c.state == "FAULT" and c.reason == "vehicle telemetry stale"


def test_a_temporary_rejection_of_the_faults_hold_is_retried_at_once():
    c, t = _flying_client()
    t, _ = _cut_telemetry(c, t)
    c.receive(_ack(mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_TEMPORARILY_REJECTED), t + 0.01)
    assert len(_holds(c.stop(t + 0.02))) == 1 and c.rejections == 1          # not 0.1 s later
    assert not _holds(c.stop(t + 0.04))


def test_a_vehicle_that_left_offboard_is_asked_the_same_way():
    c, t = _flying_client()
    sent = 0
    for k in range(1, 300):
        tk = t + k * PERIOD_S
        c.receive(_position(tk), tk)
        c.receive(_heartbeat(2 << 16), tk)            # POSCTL: the pilot took over
        out = c.step(tk, c.position_setpoint((0.0, 0.0, -2.0)))
        sent += len(_holds(out))
        if c.state == "FAULT" and not c.hold_unanswered:
            break
    assert c.reason.startswith("vehicle left OFFBOARD") and sent == 5, (c.events, sent)


def test_a_fault_before_anything_was_armed_asks_for_nothing():
    c = OffboardClient(1, stale_s=0.2, params_wanted={"MC_ROLL_P": (1.0, 50.0)})
    c.receive(_heartbeat(0, armed=False), 0.0)
    t, holds = 0.0, 0
    while c.state != "FAULT" and t < 5.0:         # the parameter is never reported: FAULT in STREAM
        c.receive(_position(t), t)
        holds += len(_holds(c.step(t, c.position_setpoint((0.0, 0.0, -2.0)))))
        t += PERIOD_S
    assert c.state == "FAULT" and "MC_ROLL_P" in c.reason
    assert holds == 0 and not c.hold_unanswered and not _holds(c.stop(t + 1.0))


def test_a_fault_of_the_loop_asks_a_flying_vehicle_to_hold_until_answered_and_spares_a_waiting_one():
    """fault(): what the app calls when its loop overran max_overruns_in_row times in a row.  A
    flying vehicle gets the Hold request at once and, unanswered, again every 0.1 s from step(),
    five in all; a client that never armed its vehicle sends nothing."""
    c, t = _flying_client()
    t_fault = 0.0                                          # times below are from the FAULT
    first = _holds(c.fault(t, "10 loop overruns in a row"))
    assert len(first) == 1 and c.state == "FAULT" and c.reason == "10 loop overruns in a row"
    assert c.fault(t, "again") == [] and c.reason == "10 loop overruns in a row"     # latched, once
    sent = []
    for k in range(1, 40):                                 # 0.78 s of cycles, no answer
        sent += [(k * PERIOD_S, m) for m in _holds(c.step(t + k * PERIOD_S, None))]
    times = [t_fault] + [s for s, _ in sent]
    gaps = [b - a for a, b in zip(times, times[1:])]
    # 4 more, 5 in all, each at the first cycle 0.1 s or more after the last (one 20 ms cycle
    # later where the sum of periods falls a hair short of 0.1 in floating point)
    assert len(sent) == 4 and all(0.1 - 1e-9 <= g <= 0.1 + PERIOD_S + 1e-9 for g in gaps), times
    waiting = OffboardClient(2, stale_s=0.2)
    assert waiting.fault(0.0, "10 loop overruns in a row") == [] and waiting.state == "FAULT"


@pytest.mark.parametrize("since_s, faults", [(0.5, False), (0.96, False), (1.04, True), (1.5, True)])
def test_a_stall_of_our_own_stream_past_the_vehicles_offboard_loss_timeout_faults_at_once(since_s, faults):
    """With the vehicle's COM_OF_LOSS_T (1.0 s) read, the first cycle more than that after the last
    setpoint we sent FAULTs and asks for Hold, sending no setpoint: the vehicle has failed safe by
    then, whatever its next 1 Hz heartbeat will say.  A shorter gap is ridden out."""
    c, t = _flying_client({"COM_OF_LOSS_T": 1.0})
    assert c.params == {"COM_OF_LOSS_T": 1.0}
    t_resume = t + since_s
    c.receive(_position(t_resume), t_resume)                  # fresh telemetry, queued through the stall
    c.receive(_heartbeat(OFFBOARD_MODE), t_resume)            # its heartbeat still says OFFBOARD
    out = c.step(t_resume, c.position_setpoint((0.0, 0.0, -2.0)))
    if not faults:
        assert c.state == "FLYING" and [m.get_type() for m in out] == ["SET_POSITION_TARGET_LOCAL_NED"], (c.events, out)
        return
    assert c.state == "FAULT" and len(_holds(out)) == 1 and len(out) == 1, (c.events, out)
    assert c.reason == (f"setpoint stream stopped for {since_s:.2f} s (this controller stalled), longer "
                        "than the vehicle's COM_OF_LOSS_T 1 s: it has left OFFBOARD"), c.reason


def test_without_the_vehicles_timeout_a_stall_is_left_to_its_heartbeat():
    """A client that never read COM_OF_LOSS_T (replaying a recording made before it did) keeps
    streaming after the same 1.5 s gap; the heartbeat rule decides."""
    c, t = _flying_client()
    c.receive(_position(t + 1.5), t + 1.5)
    out = c.step(t + 1.5, c.position_setpoint((0.0, 0.0, -2.0)))
    assert c.state == "FLYING" and [m.get_type() for m in out] == ["SET_POSITION_TARGET_LOCAL_NED"]
