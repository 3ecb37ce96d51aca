"""Parameter spaces: grids, samples, tables of cases, and parameter paths into a diagram."""
import numpy as np
import pytest

import cosim
from cosim.errors import CosimError, DiagramError
from cosim.sweeps import space, space_of

JOINT_STEP = "diagrams/joint_step_ff_mass_error.toml"


def test_grid_multiplies_axes_first_axis_slowest():
    runs = space.grid({"a.x": [1, 2], "b.y": [10, 20, 30]})
    assert len(runs) == 6
    assert runs[0] == {"a.x": 1, "b.y": 10} and runs[1] == {"a.x": 1, "b.y": 20} and runs[-1] == {"a.x": 2, "b.y": 30}
    with pytest.raises(CosimError, match="non-empty list"):
        space.grid({"a.x": 3})


def test_samples_follow_their_distribution_and_the_seed():
    runs = space.sample({"r.m": "uniform(0.9, 1.3)", "r.n": "normal(1, 0.1)", "r.c": "choice(1, 2, 'x')"},
                        4000, seed=1)
    m = np.array([r["r.m"] for r in runs])
    n = np.array([r["r.n"] for r in runs])
    assert m.min() >= 0.9 and m.max() <= 1.3 and abs(m.mean() - 1.1) < 0.01
    assert abs(n.mean() - 1.0) < 0.01 and abs(n.std() - 0.1) < 0.01
    assert {r["r.c"] for r in runs} == {1, 2, "x"}
    assert space.sample({"r.m": "uniform(0, 1)"}, 5, seed=1) == space.sample({"r.m": "uniform(0, 1)"}, 5, seed=1)
    assert space.sample({"r.m": "uniform(0, 1)"}, 5, seed=1) != space.sample({"r.m": "uniform(0, 1)"}, 5, seed=2)
    for bad, message in (("gauss(1, 2)", "uniform"), ("uniform(2, 1)", "empty"), ("normal(1)", "two numbers")):
        with pytest.raises(CosimError, match=message):
            space.sample({"r.m": bad}, 3)


def test_cases_from_csv_and_toml_factors(tmp_path):
    table = tmp_path / "cases.csv"
    table.write_text("controller.P,robot.scales.m2\n\"[1, 2, 3]\",1.25\n\"[2, 2, 2]\",0.75\n")
    assert space.cases(table) == [{"controller.P": [1, 2, 3], "robot.scales.m2": 1.25},
                                  {"controller.P": [2, 2, 2], "robot.scales.m2": 0.75}]
    spec = tmp_path / "spec.toml"
    spec.write_text('[factors.a]\ncases = [{"x.k" = 1}, {"x.k" = 2}]\n'
                    '[factors.b]\ndiagrams = ["joint*"]\ncases = [{"y.k" = 1}, {"y.k" = 2}, {"y.k" = 3}]\n')
    assert len(space.cases(spec, "diagrams/joint_step.toml")) == 6
    assert space.cases(spec, "diagrams/trajectory.toml") == [{"x.k": 1}, {"x.k": 2}]
    spec.write_text('cases = [{"x.k" = 1}]\nfactors = 3\n')
    with pytest.raises(CosimError, match="must be tables"):
        space.cases(spec)
    spec.write_text('[factors.a]\ncase = [{"x.k" = 1}]\n')
    with pytest.raises(CosimError, match="needs a list 'cases'"):
        space.cases(spec)


def test_the_spaces_combine_as_a_product():
    runs = space_of(grid={"a.x": [1, 2]}, cases=[{"b.y": 1}, {"b.y": 2}, {"b.y": 3}],
                    sample={"c.z": "uniform(0, 1)"}, n=2)
    assert len(runs) == 12 and all(set(r) == {"a.x", "b.y", "c.z"} for r in runs)


def test_paths_reach_elements_and_keys_of_table_parameters_merged_with_the_diagrams_values():
    diagram = cosim.load(JOINT_STEP)                  # its controller has scales = {m2 = 1.25}
    out = space.overrides(diagram, {"controller.scales.m3": 0.9, "controller.P[2]": 7.0, "robot.scales.m1": 1.1,
                                    "planner.final": [0.1, 0.2, 0.3]})
    assert out["controller.scales"] == {"m2": 1.25, "m3": 0.9}
    assert out["controller.P"] == [1.0, 7.0, 1.0]
    assert out["robot.scales"] == {"m1": 1.1}
    assert out["planner.final"] == [0.1, 0.2, 0.3]
    loaded = cosim.load(JOINT_STEP, out)              # the loader takes them as --set values
    assert loaded.blocks["controller"].param_values["scales"] == {"m2": 1.25, "m3": 0.9}
    assert space.value_of(diagram, "controller.P[3]") == 1.0
    assert space.value_of(diagram, "controller.scales.m2") == 1.25


def test_a_path_that_does_not_exist_names_what_is_missing():
    diagram = cosim.load(JOINT_STEP)
    with pytest.raises(DiagramError, match="no such block 'ctrl'"):
        space.check_paths(diagram, ["ctrl.P"])
    with pytest.raises(DiagramError, match="block 'controller' has no parameter 'Q'"):
        space.check_paths(diagram, ["controller.Q"])
    with pytest.raises(DiagramError, match="has no element 4"):
        space.value_of(diagram, "controller.P[4]")
    with pytest.raises(CosimError, match="BLOCK.PARAM"):
        space.check_paths(diagram, ["controller"])


def test_run_ids_are_stable_and_differ_with_the_parameters():
    assert space.run_id({"a.x": 1, "b.y": [1, 2]}) == space.run_id({"b.y": [1, 2], "a.x": 1})
    assert space.run_id({"a.x": 1}) != space.run_id({"a.x": 2})
