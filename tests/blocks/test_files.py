"""FromCSV: the cross-check input convention (time first, a repeated time is a step, columns
named as ports), on the generic and the fused path, and its errors."""
import os

import numpy as np
import pytest

from cosim.diagram import Diagram
from cosim.errors import ParameterError
from cosim_blocks.continuous import Integrator
from cosim_blocks.files import FromCSV

TABLE = "time,u,k,v[1],v[2]\n0,0,1,0,10\n1,2,1,1,10\n1,5,3,1,20\n2,5,4,-1,20\n"


@pytest.fixture
def table(tmp_path):
    path = tmp_path / "in.csv"
    path.write_text(TABLE)
    return str(path)


def test_linear_between_rows_with_a_step_at_a_repeated_time(table):
    b = FromCSV("f", file=table, dtypes={"k": "int"}, hold=["v[2]"])
    assert [(p.name, p.size, p.dtype) for p in b.outputs] == [("u", 1, "float64"), ("k", 1, "int"),
                                                             ("v", 2, "float64")]

    def y(t):
        return np.concatenate(b.output(t, None, None, ()))
    np.testing.assert_allclose(y(0.5), [1.0, 1.0, 0.5, 10.0])        # k and v[2] held
    np.testing.assert_allclose(y(1.0), [5.0, 3.0, 1.0, 20.0])        # the value from the step on
    np.testing.assert_allclose(y(np.nextafter(1.0, 0)), [2.0, 1.0, 1.0, 10.0])
    np.testing.assert_allclose(y(1.5), [5.0, 3.0, 0.0, 20.0])        # k: 3 until t = 2
    np.testing.assert_allclose(y(-1.0), y(0.0))
    np.testing.assert_allclose(y(9.0), [5.0, 4.0, -1.0, 20.0])
    assert b.next_time_event(0.0) == 1.0 and b.next_time_event(1.0) == 2.0   # k's step at 2
    assert b.next_time_event(2.0) == np.inf


@pytest.mark.parametrize("fast", (True, False))
def test_an_integrator_of_the_file_stops_at_the_step(table, fast):
    d = Diagram("csv")
    d.add(FromCSV("f", file=table, dtypes={"k": "int"}))
    d.add(Integrator("i"))
    d.connect("f.u", "i.u")
    d.log("i.y", "f.u")
    r = d.simulate(t_end=2.0, rtol=1e-9, atol=1e-12, fast=fast)
    assert r["i.y"][-1] == pytest.approx(1.0 + 5.0, abs=1e-9)        # int of u: 1 + 5
    assert np.min(np.abs(r.time - 1.0)) < 1e-12


@pytest.mark.parametrize("text, message", [
    ("time,u\n0,1\n2,2\n1,3\n", "line 4: time 1 s is before the time of the line above"),
    ("time,u\n0,1\n1,x\n", "line 3, column 'u': 'x' is not a number"),
    ("time,u\n0,1\n1,2,3\n", "line 3: 3 values for 2 columns"),
    ("time,u,u\n0,1,2\n", "each named once"),
    ("time,J1.w\n0,1\n", "column 'J1.w' is no port name"),
    ("time,v[1],v[3]\n0,1,2\n", "without a gap"),
    ("", "the file is empty"),
    ("time,u\n", "a header and no rows"),
])
def test_bad_files_name_the_line(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ParameterError, match=message) as info:
        FromCSV("f", file=str(path))
    assert str(info.value).startswith(f"block 'f' (FromCSV, file '{path}'): ")


def test_ports_name_columns_that_are_no_port_names(tmp_path):
    path = tmp_path / "in.csv"
    path.write_text("time,J1.w,x\n0,1,5\n1,3,5\n")
    b = FromCSV("f", file=str(path), ports={"w": ["J1.w"]})
    assert [p.name for p in b.outputs] == ["w"]
    assert b.output(0.5, None, None, ())[0][0] == 2.0
    with pytest.raises(ParameterError, match="no column 'J2.w'"):
        FromCSV("f", file=str(path), ports={"w": ["J2.w"]})


def test_a_missing_file(tmp_path):
    with pytest.raises(ParameterError, match="file not found"):
        FromCSV("f", file=str(tmp_path / "none.csv"))


@pytest.mark.parametrize("make, message", [
    (os.mkfifo, "the CSV file is not a regular file"),          # opened, it would block
    (lambda p: os.symlink("/dev/zero", p), "the CSV file is not a regular file"),
    (lambda p: open(p, "wb").write(b"time,u\n0,1\n\xff\n"), r"in.csv.\):3: the CSV file is not UTF-8"),
])
def test_a_file_that_is_no_regular_text_is_refused_unread(tmp_path, make, message):
    path = tmp_path / "in.csv"
    make(path)
    with pytest.raises(ParameterError, match=f"block 'f' .*{message}"):
        FromCSV("f", file=str(path))
