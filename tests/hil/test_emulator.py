"""The axes emulator: servo loop, watchdog, refresh schedule, refused writes.

In-process tests run the Controller in emulated time (no wall clock); the
last ones talk Modbus/TCP to the real emulator subprocess."""

import math
import time

import numpy as np
import pytest

from cosim.errors import CosimError
from cosim_blocks.robot.axes import registers as R
from cosim_blocks.robot.axes.client import AxesClient
from cosim_blocks.robot.axes.emulator import (EXC_ADDRESS, EXC_STATE, EXC_VALUE, Controller, Refused,
                                motor_range, robot_axes)

HB = R.BY_NAME["HEARTBEAT"].address
CMD = R.BY_NAME["COMMAND"].address
REF = R.BY_NAME["QM_REF[1]"].address


def controller(watchdog_s=0.5, update_hz=100.0, jitter=0.0, **axes_kw):
    axes = robot_axes(**axes_kw)
    return Controller(axes, motor_range(axes.gear), watchdog_s=watchdog_s,
                      update_hz=update_hz, jitter=jitter, rng=np.random.default_rng(1))


def setpoint_words(q):
    words = []
    for v in q:
        words += R.encode_f32(v)
    return words


def run_host(ctrl, seconds, qm_ref=None, period_s=0.01, beat=True):
    """The host's cycle in emulated time: heartbeat (+ set-points), then wait a period."""
    ax = ctrl.axes
    per = round(period_s / ax.dt)
    for _ in range(round(seconds / period_s)):
        if beat:
            ctrl.write(HB, [(ctrl.heartbeat + 1) & 0xFFFF])
        if qm_ref is not None:
            ctrl.write(REF, setpoint_words(qm_ref))
        ctrl.run_until(ax.ticks + per)


def published(ctrl):
    return R.decode_table(ctrl.table)


def test_move_reaches_setpoints_at_the_speed_limit():
    ctrl = controller()
    ax = ctrl.axes
    ctrl.write(CMD, [R.CMD_ENABLE])
    start = ax.qm
    target = start + np.radians([30.0, 20.0, -25.0])
    vmax = math.radians(60.0) / 0.5   # 60 deg/s of the joint, n = 1/2
    prof_speed = 0.0
    for _ in range(250):  # 2.5 s emulated in 10 ms host cycles
        before = ax.c[0:3].copy()
        run_host(ctrl, 0.01, qm_ref=target)
        prof_speed = max(prof_speed, np.max(np.abs(ax.c[0:3] - before)) / 0.01)
    assert prof_speed == pytest.approx(vmax, rel=1e-6)
    assert np.degrees(np.abs(ax.qm - target)).max() < 0.2
    table = published(ctrl)
    assert table["STATUS"] & R.ST_IN_POSITION and table["STATUS"] & R.ST_ENABLED
    assert not table["STATUS"] & (R.ST_FAULT | R.ST_MOVING)
    assert [table[f"QM[{i}]"] for i in (1, 2, 3)] == pytest.approx(ax.qm, abs=1e-6)
    assert 0 <= ax.ticks * ax.dt * 1000 - table["TIME_MS"] <= 10.0


def test_a_60_deg_motor_move_takes_its_profile_time():
    # 60 deg of the motor = 30 deg of the joint at 60 deg/s: the profile takes 0.5 s
    ctrl = controller()
    ax = ctrl.axes
    ctrl.write(CMD, [R.CMD_ENABLE])
    start = ax.qm[0]
    target = ax.qm + np.radians([60.0, 0.0, 0.0])
    run_host(ctrl, 0.25, qm_ref=target)
    assert math.degrees(ax.c[0] - start) == pytest.approx(30.0, abs=0.01)
    assert math.degrees(ax.qm[0] - start) == pytest.approx(30.0, abs=2.0)
    assert ax.moving[0] and not ax.in_position[0]
    run_host(ctrl, 0.3, qm_ref=target)
    assert ax.c[0] == ax.target[0] == pytest.approx(target[0], rel=1e-7)
    assert not ax.moving[0]


@pytest.mark.parametrize("backlash_deg", [0.0, 5.0])
def test_enable_holds_the_present_angles_and_stop_ends_the_move(backlash_deg):
    ctrl = controller(qa0=(0.3, 0.5, -0.2), backlash_deg=backlash_deg)
    ax = ctrl.axes
    ctrl.run_until(round(2.0 / ax.dt))   # braked: with backlash the arms rattle, then rest on a flank
    rest, arm = ax.qm, ax.qa
    ctrl.write(CMD, [R.CMD_ENABLE])
    assert ax.target == pytest.approx(rest)
    sag = 0.0
    for _ in range(100):  # the brakes open bumplessly: the arm does not sag
        run_host(ctrl, 0.01)
        sag = max(sag, np.degrees(np.abs(ax.qm - rest)).max(),
                  np.degrees(np.abs(ax.qa - arm)).max())
    # with backlash the arm still trembles on its flank when the brakes open
    assert sag < (0.5 if backlash_deg else 0.05)
    target = rest + np.radians([40.0, 40.0, 40.0])
    run_host(ctrl, 0.2, qm_ref=target)
    ctrl.write(CMD, [R.CMD_STOP])
    held = ax.target
    assert np.all(held < target) and np.all(held > rest)
    run_host(ctrl, 1.5)
    assert np.degrees(np.abs(ax.qm - held)).max() < 0.5
    assert ax.enabled.all()


def test_watchdog_trips_when_the_heartbeat_stalls_and_reset_clears_it():
    ctrl = controller(watchdog_s=0.2)
    ax = ctrl.axes
    ctrl.write(CMD, [R.CMD_ENABLE])
    run_host(ctrl, 0.5)
    assert not ctrl.watchdog_tripped
    last_beat = ctrl.heartbeat_tick  # the last cycle's heartbeat
    ctrl.write(HB, [ctrl.heartbeat])  # the same value again is no heartbeat
    ctrl.run_until(last_beat + ctrl.watchdog_ticks - 1)
    assert not ctrl.watchdog_tripped
    ctrl.run_until(last_beat + ctrl.watchdog_ticks)
    assert ctrl.watchdog_tripped and ctrl.fault
    assert ax.target == pytest.approx(ax.c[0:3])  # stopped where the profile was
    status = published(ctrl)["STATUS"]
    assert status & R.ST_WATCHDOG and status & R.ST_FAULT
    with pytest.raises(Refused) as err:
        ctrl.write(REF, setpoint_words(ax.qm))
    assert err.value.code == EXC_STATE
    with pytest.raises(Refused) as err:
        ctrl.write(CMD, [R.CMD_ENABLE])
    assert err.value.code == EXC_STATE
    ctrl.write(CMD, [R.CMD_RESET])
    assert not (ctrl.fault or ctrl.watchdog_tripped or ax.enabled.any())
    ctrl.write(CMD, [R.CMD_ENABLE])
    run_host(ctrl, 0.5)
    assert not ctrl.watchdog_tripped


def test_watchdog_only_watches_enabled_axes():
    ctrl = controller(watchdog_s=0.1)
    ctrl.run_until(round(1.0 / ctrl.axes.dt))
    assert not ctrl.watchdog_tripped


@pytest.mark.parametrize("address, words, code", [
    (REF, R.encode_f32(float("nan")) + R.encode_f32(0.0) + R.encode_f32(0.0), EXC_VALUE),
    (REF + 2, R.encode_f32(float("inf")), EXC_VALUE),
    (REF + 2, R.encode_f32(math.radians(-61.0)), EXC_VALUE),   # axis 2 >= -60 deg motor
    (REF + 4, R.encode_f32(math.radians(271.0)), EXC_VALUE),   # axis 3 <= 270 deg motor
    (REF + 1, [0x3F80], EXC_ADDRESS),                          # half a float
    (REF, [0x3F80], EXC_ADDRESS),
    (CMD, [0], EXC_VALUE),
    (CMD, [9], EXC_VALUE),
    (0, [1], EXC_ADDRESS),                                     # read-only
    (R.BY_NAME["QM[1]"].address, R.encode_f32(0.0), EXC_ADDRESS),
    (R.N_REGISTERS - 1, [0], EXC_ADDRESS),
])
def test_malformed_writes_are_refused_without_harm(address, words, code):
    ctrl = controller()
    ctrl.write(CMD, [R.CMD_ENABLE])
    run_host(ctrl, 0.05)
    before = list(ctrl.table)
    targets, heartbeat = ctrl.axes.target, ctrl.heartbeat
    with pytest.raises(Refused) as err:
        ctrl.write(address, words)
    assert err.value.code == code
    assert ctrl.table == before
    assert ctrl.axes.target == pytest.approx(targets) and ctrl.heartbeat == heartbeat
    assert ctrl.axes.enabled.all() and not ctrl.fault


def test_a_write_is_checked_whole():
    ctrl = controller()
    ctrl.write(CMD, [R.CMD_ENABLE])
    targets = ctrl.axes.target
    words = [(ctrl.heartbeat + 1) & 0xFFFF] + setpoint_words([0.1, 0.1, float("nan")])
    with pytest.raises(Refused):
        ctrl.write(HB, words)
    assert ctrl.axes.target == pytest.approx(targets) and ctrl.heartbeat == 0


def test_setpoints_are_refused_while_disabled():
    ctrl = controller()
    with pytest.raises(Refused) as err:
        ctrl.write(REF, setpoint_words([0.1, 0.1, 0.1]))
    assert err.value.code == EXC_STATE


@pytest.mark.parametrize("update_hz, jitter", [(100.0, 0.0), (11.0, 0.27)])
def test_measurements_refresh_at_the_rate_with_jitter(update_hz, jitter):
    ctrl = controller(update_hz=update_hz, jitter=jitter)
    ax = ctrl.axes
    ctrl.write(CMD, [R.CMD_ENABLE])
    ctrl.write(REF, setpoint_words(ax.qm + 0.5))
    stamps = []
    for _ in range(round(20 * update_hz)):  # bounded: one refresh per call
        ctrl.run_until(ctrl.next_refresh)
        stamps.append(ax.ticks * ax.dt)
        if len(stamps) == 3:
            # between refreshes the host sees the same measurements
            seen = published(ctrl)
            ctrl.run_until(ctrl.next_refresh - 1)
            assert published(ctrl)["QM[1]"] == seen["QM[1]"]
            assert ax.qm[0] != pytest.approx(seen["QM[1]"], abs=1e-9)
        ctrl.write(HB, [(ctrl.heartbeat + 1) & 0xFFFF])
    intervals = np.diff(stamps)
    nominal = 1.0 / update_hz
    tick = ax.dt
    assert intervals.min() >= nominal * (1 - jitter) - tick
    assert intervals.max() <= nominal * (1 + jitter) + tick
    assert intervals.mean() == pytest.approx(nominal, rel=0.03)
    if jitter:  # the seed's 8 to 14 Hz logging
        assert 1 / intervals.max() < 9.0 and 1 / intervals.min() > 13.5
        assert 1 / intervals.max() > 8.0 and 1 / intervals.min() < 15.5


def test_backlash_lets_the_motor_turn_inside_the_gap():
    # joint 1 has no gravity; 3 deg motor = 1.5 deg arm, inside a 5 deg gap (2.5 deg each side)
    results = {}
    for backlash in (0.0, 5.0):
        ctrl = controller(backlash_deg=backlash)
        ax = ctrl.axes
        ctrl.write(CMD, [R.CMD_ENABLE])
        run_host(ctrl, 1.0, qm_ref=ax.qm + np.radians([3.0, 0.0, 0.0]))
        results[backlash] = math.degrees(ax.qa[0])
    assert results[0.0] == pytest.approx(1.5, abs=0.05)
    assert abs(results[5.0]) < 0.05


def test_backlash_lets_gravity_pull_the_arm_through_the_gap():
    # joint 2 hangs against one flank: the arm sits half the gap below the motor's angle
    rest = {}
    for backlash in (0.0, 5.0):
        ctrl = controller(backlash_deg=backlash, qa0=(0.0, 0.5, 0.0))
        ax = ctrl.axes
        ctrl.write(CMD, [R.CMD_ENABLE])
        run_host(ctrl, 0.5, qm_ref=ax.qm + np.radians([0.0, 20.0, 0.0]))
        run_host(ctrl, 2.5)
        rest[backlash] = math.degrees(ax.qa[1] - ax.gear[1] * ax.qm[1])
    assert rest[5.0] - rest[0.0] == pytest.approx(-2.5, abs=0.05)


def test_controller_rejects_bad_options():
    axes = robot_axes()
    with pytest.raises(CosimError, match="--jitter"):
        Controller(axes, motor_range(axes.gear), jitter=1.5)
    with pytest.raises(CosimError, match="--update-hz"):
        Controller(axes, motor_range(axes.gear), update_hz=0.0)


# -- over Modbus/TCP, against the real emulator process ------------------------------

def test_the_map_reads_with_function_3_and_4(emulator):
    from pymodbus.client import ModbusTcpClient

    c = ModbusTcpClient("127.0.0.1", port=emulator.port, timeout=2)
    assert c.connect()
    try:
        hr = c.read_holding_registers(0, count=R.N_REGISTERS)
        ir = c.read_input_registers(0, count=R.N_REGISTERS)
        assert not hr.isError() and not ir.isError()
        table = R.decode_table(hr.registers)
        assert table["MAP_VERSION"] == R.MAP_VERSION and table["WATCHDOG_MS"] == 2000
        assert R.decode_table(ir.registers)["MAP_VERSION"] == R.MAP_VERSION
        beyond = c.read_holding_registers(0, count=R.N_REGISTERS + 1)
        assert beyond.isError() and beyond.exception_code == EXC_ADDRESS
    finally:
        c.close()


@pytest.mark.parametrize("address, words, code", [
    (0, [7], EXC_ADDRESS),
    (R.BY_NAME["QM[2]"].address, R.encode_f32(1.0), EXC_ADDRESS),
    (R.N_REGISTERS, [0], EXC_ADDRESS),
    (REF, R.encode_f32(float("nan")), EXC_VALUE),
    (REF, R.encode_f32(100.0), EXC_VALUE),
    (CMD, [42], EXC_VALUE),
    (REF + 1, [0], EXC_ADDRESS),
])
def test_malformed_writes_are_refused_over_modbus(emulator, address, words, code):
    with AxesClient(port=emulator.port, timeout=2) as c:
        c.reset()
        c.enable()
        before = c.read_fresh()
        with pytest.raises(ValueError, match=f"Modbus exception {code} "):
            c.write(address, words)
        after = c.read_fresh()
        assert after.qm_ref == pytest.approx(before.qm_ref)
        assert after.enabled and not after.fault
        c.reset()
    assert "refused write" in emulator.log()


def test_single_register_write_of_half_a_float_is_refused(emulator):
    from pymodbus.client import ModbusTcpClient

    c = ModbusTcpClient("127.0.0.1", port=emulator.port, timeout=2)
    assert c.connect()
    try:
        r = c.write_register(REF, 0x3F80)
        assert r.isError() and r.exception_code == EXC_ADDRESS
    finally:
        c.close()


def test_watchdog_trips_over_tcp_when_the_host_stops(start_emulator):
    emu = start_emulator("--watchdog-s", "0.3")
    with AxesClient(port=emu.port, timeout=2) as c:
        c.enable()
        m = None
        for _ in range(20):
            m = c.cycle(c.read().qm_ref)
        assert m.enabled and not m.watchdog_tripped
        for _ in range(100):  # bounded poll, reads do not feed the watchdog
            m = c.read()
            if m.watchdog_tripped:
                break
            time.sleep(0.02)
        assert m.watchdog_tripped and m.fault
        with pytest.raises(ValueError, match="exception 4"):
            c.cycle(m.qm_ref)
        c.reset()
        assert not c.read_fresh().fault
    assert "watchdog tripped" in emu.log()


def test_servo_integration_matches_a_tight_reference():
    # the plant alone (all gains 0, brakes off) swinging from rest away from equilibrium:
    # RK4 at 0.1 ms against scipy's DOP853 at rtol 1e-11 over 0.2 s (Radau agrees)
    from scipy.integrate import solve_ivp

    from cosim_blocks.robot.dynamics import plant_derivatives

    zero = {k: 0.0 for k in ("kp", "ki", "kd", "kv", "kvff")}
    axes = robot_axes(gains=zero)
    axes.x[0:3] = [0.2, 0.4, -0.3]          # arm off its rest: springs and gravity act
    x0 = axes.x.copy()
    axes.enable()
    axes.advance(2000)
    stick = np.zeros(3)

    def f(t, x):
        dx = np.empty(12)
        plant_derivatives(x, np.zeros(3), axes.p, int(axes.opts[0]), int(axes.opts[1]), stick,
                          dx)
        return dx

    ref = solve_ivp(f, (0.0, 0.2), x0, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
    assert np.abs(ref[6:9] - x0[6:9]).max() > 0.5           # a large, fast swing
    assert np.abs(axes.x[0:3] - ref[0:3]).max() < 1e-5      # rad
    assert np.abs(axes.x[6:9] - ref[6:9]).max() < 1e-5


def test_inside_the_gap_no_joint_torque_passes():
    from cosim_blocks.robot.dynamics import plant_derivatives
    from cosim_blocks.robot.parameters import PARAM_INDEX
    from cosim_blocks.robot.axes.servo import _rhs

    axes = robot_axes(backlash_deg=5.0)
    x = axes.x.copy()
    x[0:3] += np.radians([1.0, -2.0, 2.4])   # twist inside the 2.5 deg half gap
    x[3:6] = [0.3, -0.2, 0.1]
    x[9:12] = [1.0, 2.0, -1.0]
    tau = np.array([0.1, -0.2, 0.3])
    free = axes.p.copy()
    for name in ("K", "D"):
        free[PARAM_INDEX[f"{name}1"]:PARAM_INDEX[f"{name}1"] + 3] = 0.0
    expected = np.empty(12)
    plant_derivatives(x, tau, free, int(axes.opts[0]), int(axes.opts[1]), np.zeros(3), expected)
    dx = np.empty(12)
    _rhs(x, tau, axes.p, axes.opts, np.zeros(3), axes.gear, axes.half_gap,
         np.zeros(3, dtype=np.bool_), dx, np.empty((2, 12)), np.empty(12))
    assert dx == pytest.approx(expected, rel=1e-12, abs=1e-12)
