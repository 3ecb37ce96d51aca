"""The register encoding and the Modbus/TCP client, against the real emulator process."""

import math
import time
import socket

import numpy as np
import pytest
from hypothesis import given, strategies as st

from cosim_blocks.robot.axes import registers as R
from cosim_blocks.robot.axes.client import AxesClient, Measurement

from cosim_blocks.robot.axes.process import HOST, free_port


# -- registers -------------------------------------------------------------------------

def test_float32_is_two_registers_high_word_first():
    assert R.encode_f32(1.0) == [0x3F80, 0x0000]
    assert R.encode_f32(-2.5) == [0xC020, 0x0000]
    assert R.decode_f32([0x4049, 0x0FDB]) == pytest.approx(math.pi, rel=1e-7)


def test_float32_matches_pymodbus_big_word_order():
    from pymodbus.client import ModbusTcpClient as C

    for v in (0.1, -123.456, 6.25e-3):
        assert R.encode_f32(v) == C.convert_to_registers(v, C.DATATYPE.FLOAT32, "big")


@given(st.floats(width=32, allow_nan=False))
def test_float32_round_trip(v):
    assert R.decode_f32(R.encode_f32(v)) == v


@given(st.integers(0, 2**32 - 1))
def test_u32_round_trip(v):
    assert R.decode_u32(R.encode_u32(v)) == v


def test_the_map_is_contiguous_and_its_writable_part_is_one_block():
    at = 0
    for reg in R.REGISTERS:
        assert reg.address == at and reg.access in ("R", "RW") and reg.type in R.WIDTH
        at = reg.end
    assert at == R.N_REGISTERS <= 125  # one Modbus read gets it all
    writable = [r for r in R.REGISTERS if r.access == "RW"]
    assert writable[0].address == R.WRITE_START and writable[-1].end == R.WRITE_END
    assert all(a.end == b.address for a, b in zip(writable, writable[1:]))
    assert R.CYCLE_WRITE_START == R.BY_NAME["HEARTBEAT"].address
    assert R.BY_NAME["QM_REF[1]"].address == R.BY_NAME["HEARTBEAT"].end


def test_measurement_decodes_a_table():
    words = [0] * R.N_REGISTERS
    for name, value in {"TIME_MS": 70000, "QM[2]": 0.25, "QMD[3]": -1.5, "STATUS": 5,
                        "QM_REF[1]": 0.125}.items():
        reg = R.BY_NAME[name]
        words[reg.address:reg.end] = R.encode(reg, value)
    m = Measurement.from_words(words)
    assert m.time == pytest.approx(70.0) and m.qm[1] == 0.25 and m.qmd[2] == -1.5
    assert m.qm_ref[0] == 0.125 and m.enabled and m.in_position and not m.fault


# -- client against the emulator ------------------------------------------------------------

def test_connecting_to_nothing_fails_clearly():
    port = free_port()
    c = AxesClient(HOST, port, timeout=0.5)
    with pytest.raises(ConnectionError, match=f"127.0.0.1:{port}"):
        c.connect()


def test_a_silent_server_gives_a_timeout():
    with socket.socket() as listener:
        listener.bind((HOST, 0))
        listener.listen(1)
        c = AxesClient(HOST, listener.getsockname()[1], timeout=0.3)
        with pytest.raises(TimeoutError, match="no answer"):
            c.connect()
        c.close()


def test_cycle_writes_setpoints_and_heartbeat_and_reads_back(emulator):
    with AxesClient(port=emulator.port, timeout=2) as c:
        c.reset()
        c.enable()
        start = c.read_fresh()
        assert start.enabled
        ref = start.qm + np.array([0.01, -0.02, 0.03])
        hb = c.heartbeat
        c.cycle(ref)
        m = c.read_fresh()  # the published snapshot after the write
        assert c.heartbeat == (hb + 1) & 0xFFFF == m.heartbeat
        assert m.qm_ref == pytest.approx(ref, rel=1e-6)
        c.reset()


def test_a_new_client_continues_the_heartbeat(emulator):
    with AxesClient(port=emulator.port, timeout=2) as a:
        a.reset()
        a.enable()
        a.read_fresh()
        for _ in range(5):
            a.beat()
        last = a.heartbeat
        assert a.read_fresh().heartbeat == last
    with AxesClient(port=emulator.port, timeout=2) as b:
        assert b.heartbeat == last
        b.beat()
        assert b.read_fresh().heartbeat == (last + 1) & 0xFFFF
        b.reset()


def test_setpoints_drive_the_measured_angles(emulator):
    with AxesClient(port=emulator.port, timeout=2) as c:
        c.reset()
        c.enable()
        start = c.read_fresh().qm
        ref = start + np.radians([10.0, -8.0, 12.0])   # 0.2 s of profile at 60 deg/s
        m = None
        for _ in range(300):  # at most ~3 s of 10 ms cycles
            m = c.cycle(ref)
            if m.in_position and m.qm_ref == pytest.approx(ref, rel=1e-6):
                break
            time.sleep(0.01)
        assert m.in_position
        assert np.degrees(np.abs(m.qm - ref)).max() < 0.6
        c.reset()


def test_a_killed_emulator_gives_a_clear_error_and_a_restarted_one_is_reached(start_emulator):
    emu = start_emulator()
    c = AxesClient(port=emu.port, timeout=0.5, reconnect=2, reconnect_delay=0.05)
    c.connect()
    c.beat()
    emu.kill()
    with pytest.raises(ConnectionError, match=f"127.0.0.1:{emu.port}"):
        c.read()
    start_emulator(port=emu.port)
    m = c.read()  # the old connection is dead: the client reconnects and repeats
    assert m.heartbeat == 0
    c.close()


def test_docs_show_every_register_at_its_address():
    from pathlib import Path

    doc = (Path(__file__).parents[2] / "docs" / "hil.md").read_text()
    for reg in R.REGISTERS:
        addr = f"{reg.address}" if reg.width == 1 else f"{reg.address}-{reg.end - 1}"
        assert f"| {addr} | `{reg.name}` | {reg.type} | {reg.unit} | {reg.access} |" in doc
