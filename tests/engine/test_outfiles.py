"""Files written only as regular files (issue 24 item 6): a result CSV, a live recording and
any file written through cosim.outfiles refuse a FIFO or a link in the target's place and
leave it as it is; a regular file is replaced whole; a failed write leaves no partial file."""
import os
import stat

import numpy as np
import pytest

from cosim import outfiles
from cosim.errors import CosimError
from cosim.live.recorder import Recorder
from cosim.result import Result


@pytest.fixture
def places(tmp_path):
    """{kind: path}: a FIFO, a link to a file outside, a folder; the outside file."""
    os.mkfifo(tmp_path / "fifo.csv")
    outside = tmp_path.parent / f"{tmp_path.name}-outside.txt"
    outside.write_text("keep me")
    (tmp_path / "link.csv").symlink_to(outside)
    (tmp_path / "folder.csv").mkdir()
    return {"a FIFO": tmp_path / "fifo.csv", "a symbolic link": tmp_path / "link.csv",
            "a folder": tmp_path / "folder.csv"}, outside


def _result():
    return Result(np.array([0.0, 1.0]), ["g.y"], np.array([[1.0], [2.0]]))


@pytest.mark.parametrize("kind", ["a FIFO", "a symbolic link", "a folder"])
@pytest.mark.parametrize("writer", ["csv", "recording"])
def test_a_fifo_link_or_folder_is_refused_and_left_as_it_is(places, kind, writer):
    paths, outside = places
    path = paths[kind]
    with pytest.raises(CosimError, match=f"is {kind}, not a regular file"):
        if writer == "csv":
            _result().to_csv(path)
        else:
            Recorder(path, ["g.y"])
    assert outside.read_text() == "keep me"
    assert stat.S_ISFIFO(os.lstat(paths["a FIFO"]).st_mode) and os.path.islink(paths["a symbolic link"])
    assert not [p for p in os.listdir(path.parent) if p.endswith(".part")]


def test_a_regular_file_is_replaced_whole_and_a_failed_write_leaves_nothing(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old")
    _result().to_csv(target)
    assert target.read_text().splitlines()[0] == "time,g.y"
    with pytest.raises(RuntimeError):
        with outfiles.written(target, "file") as partial:
            open(partial, "w").write("half")
            raise RuntimeError("disk full")
    assert target.read_text().splitlines()[0] == "time,g.y" and os.listdir(tmp_path) == ["out.csv"]


def test_a_recording_of_other_columns_is_not_appended_to(tmp_path):
    """The console appends to an existing recording (a restart after an emergency stop): one of
    another diagram got rows under its own header; the same columns are still appended to."""
    path = tmp_path / "rec.csv"
    path.write_text("time,a.y,b.y\n0.0,1.0,2.0\n")
    with pytest.raises(CosimError, match=r"--record .*rec.csv: it records other columns \(time, a.y, b.y\) "
                                         r"than this run \(time, g.y\): choose another file"):
        Recorder(path, ["g.y"])
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00garbage\n")
    with pytest.raises(CosimError, match="it records other columns"):
        Recorder(tmp_path / "bin.csv", ["g.y"])
    assert path.read_text() == "time,a.y,b.y\n0.0,1.0,2.0\n"
    again = Recorder(path, ["a.y", "b.y"])
    again.write(0.5, [3.0, 4.0])
    again.close()
    assert path.read_text().splitlines() == ["time,a.y,b.y", "0.0,1.0,2.0", "0.5,3.0,4.0"]
