"""The README's Python section runs as written (in a fresh folder beside the diagrams)."""
import os
import re

import matplotlib.figure
import numpy as np
import pandas as pd

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def python_section():
    with open(os.path.join(ROOT, "README.md")) as fh:
        text = fh.read()
    section = text[text.index("### From Python"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_python_section_runs_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    os.symlink(os.path.join(ROOT, "diagrams"), tmp_path / "diagrams")
    namespace = {}
    exec(compile(python_section(), "README.md", "exec"), namespace)
    result, df, fig = namespace["result"], namespace["df"], namespace["fig"]
    assert repr(result).startswith("<Result ") and "solver" in repr(result)
    assert isinstance(df, pd.DataFrame) and df.index.name == "time"
    assert df.attrs["units"]["robot.qa[2]"] == "rad"
    np.testing.assert_array_equal(df["robot.qa[2]"].to_numpy(), result["robot.qa[2]"])
    assert isinstance(fig, matplotlib.figure.Figure) and len(fig.axes) == 1
    assert (tmp_path / "out.csv").stat().st_size > 0 and (tmp_path / "out.png").stat().st_size > 0
    assert abs(namespace["step"]["plant.y"][-1] - 0.01) < 5e-4
