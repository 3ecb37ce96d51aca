"""The C fragments of the robot's blocks (blocks/robot/c/) on the generated dynamics
(fmus/robot/robot_dynamics.c): see blocks/c/block.h and cosim.fmi.cmodel.CBlock."""
from pathlib import Path

import cosim_fmus.robot
from cosim_blocks.ccode import fragment, source
from cosim.fmi.cmodel import RealParameter

from .parameters import PARAM_NAMES, load_parameters

C_DIR = Path(__file__).resolve().parent / "c"
FMU_DIR = Path(cosim_fmus.robot.__file__).resolve().parent
DYNAMICS = (source(FMU_DIR / "robot_dynamics.c"), source(FMU_DIR / "robot_dynamics.h"))


def model_parameters(p_robot, doc="") -> tuple:
    """The robot parameter vector as FMU parameters named like blocks/robot/parameters.toml."""
    units = load_parameters().units
    return tuple(RealParameter(name, float(v), units.get(name, "1"), f"robot model parameter {name}{doc}")
                 for name, v in zip(PARAM_NAMES, p_robot))


def robot_fragment(block, prefix, *functions, real_parameters=(), model=True, **fields):
    """A fragment of blocks/robot/c/robot_blocks.c; model: the block's own robot parameters follow."""
    if model:
        real_parameters = (*real_parameters, *model_parameters(block.p_robot, " (the block's own copy)"))
    return fragment(prefix, C_DIR / "robot_blocks.c", *functions, extra_sources=DYNAMICS,
                    real_parameters=real_parameters, **fields)


def plant_fragment(model):
    """The FlexibleRobot's fragment from the CModel of its FMU (fmus/robot/robot_cmodel.py)."""
    model_sources = dict(model.c_sources)
    return fragment("flexible_robot", C_DIR / "flexible_robot.c", "derivatives", "zero_crossings", "event",
                    "initial", "jacobian", extra_sources=(("robot_model.inc", model_sources["robot_model.c"]), *DYNAMICS),
                    real_parameters=tuple(model.real_parameters), integer_parameters=tuple(model.integer_parameters),
                    state_names=tuple(model.states), n_zero_crossings=model.n_event_indicators,
                    modes=tuple(model.modes))
