"""The CModel of the FlexibleRobot plant (seed 4.44, 4.45): what `cosim export-fmu` builds
into the robot FMU.

FMU interface: input tau[1..3] (N.m, motor torques); outputs qa, qad (arm side) and qm,
qmd (motor side), each [1..3] (rad, rad/s), which are also the 12 states; parameters:
every robot parameter of blocks/robot/parameters.py with its unit, qa0[1..3] (rad, the
arm angles of the static equilibrium it starts in), motor_form and friction_model; modes
slip[1..3] (Coulomb friction: 0 motor j stuck, +1 / -1 slipping forward / backward). Events
are structural, as in the block: an FMU exported with Coulomb friction declares three event
indicators (see robot_model.c for the stick/slip rule) and may be switched to the viscous
models; one exported with a viscous model declares none and refuses Coulomb friction (an
importer integrates it without looking for roots).
The C code is fmus/robot/robot_model.c on top of robot_dynamics.c (generated from the
same sympy model as the numba plant in blocks/robot/dynamics.py), with the plant's exact
partials (model_jacobian) for the directional derivatives and the CS integrator.
"""
from pathlib import Path

import numpy as np

from cosim_blocks.robot.dynamics import (FRICTION_COULOMB, FRICTION_SEED, FRICTION_VISCOUS, MOTOR_CONSISTENT,
                                   MOTOR_SEED)
from cosim_blocks.robot.parameters import NP, PARAM_NAMES, RobotParameters, load_parameters
from cosim.errors import ParameterError
from cosim.fmi.cmodel import CModel, DefaultExperiment, IntegerParameter, RealParameter, Signal

ROBOT_DIR = Path(__file__).resolve().parent
C_FILES = ("robot_model.c", "robot_dynamics.c", "robot_dynamics.h")
MOTOR_FORMS = {MOTOR_SEED: "seed's literal motor equation (Appendix C)",
               MOTOR_CONSISTENT: "consistent link-side motor equation"}
FRICTION_MODELS = {FRICTION_VISCOUS: "viscous 6.2", FRICTION_COULOMB: "Coulomb and viscous 6.1, stick/slip",
                   FRICTION_SEED: "Appendix C viscous Ffric"}
MOTOR_FORM_NAMES = {"seed": MOTOR_SEED, "consistent": MOTOR_CONSISTENT}
FRICTION_NAMES = {"viscous": FRICTION_VISCOUS, "coulomb": FRICTION_COULOMB, "seed": FRICTION_SEED}

_DESCRIPTIONS = {
    "m": "mass of link {j}", "n": "gear ratio of joint {j} (link speed / motor speed)",
    "Gx": "centre of gravity of link {j}, x in the link frame", "Gy": "centre of gravity of link {j}, y in the link frame",
    "Gz": "centre of gravity of link {j}, z in the link frame",
    "Ixx": "inertia Ixx of link {j} about its centre of gravity", "Iyy": "inertia Iyy of link {j} about its centre of gravity",
    "Izz": "inertia Izz of link {j} about its centre of gravity",
    "Ixy": "product of inertia Ixy of link {j} (CAD sign)", "Ixz": "product of inertia Ixz of link {j} (CAD sign)",
    "Iyz": "product of inertia Iyz of link {j} (CAD sign)",
    "L": "length of link {j}", "Imzz": "motor inertia of joint {j}", "K": "stiffness of joint {j} (link side)",
    "D": "damping of joint {j} (link side)", "Ffric": "Appendix C viscous friction of joint {j}",
    "a": "Coulomb friction of joint {j} (6.1)", "b": "viscous friction of joint {j} (6.1)",
    "c": "viscous friction of joint {j} (6.2)",
}


def _description(name: str) -> str:
    if name == "g":
        return "gravitational acceleration"
    return _DESCRIPTIONS[name[:-1]].format(j=name[-1])


def _code(value, names: dict, what: str) -> int:
    if isinstance(value, str):
        if value not in names:
            raise ParameterError(f"robot: {what} {value!r} unknown (known: {', '.join(names)})")
        return names[value]
    return int(value)


def robot_c_model_from(parameters: RobotParameters, qa0=(0.0, 0.0, 0.0), motor_form=MOTOR_SEED,
                       friction_model=FRICTION_VISCOUS, name: str = "robot") -> CModel:
    """The CModel of the plant with these parameters (SI), start angles qa0 (rad) and model switches
    (codes of cosim_blocks.robot.dynamics or names: "seed"/"consistent", "viscous"/"coulomb"/"seed")."""
    motor_form = _code(motor_form, MOTOR_FORM_NAMES, "motor_form")
    friction_model = _code(friction_model, FRICTION_NAMES, "friction_model")
    if motor_form not in MOTOR_FORMS or friction_model not in FRICTION_MODELS:
        raise ParameterError(f"robot: motor_form {motor_form} / friction_model {friction_model} unknown")
    qa0 = np.asarray(qa0, dtype=float).ravel()
    if qa0.shape != (3,):
        raise ParameterError(f"robot: qa0 must have 3 angles (rad), got {qa0.size}")
    assert len(PARAM_NAMES) == NP
    sources = [(f, (ROBOT_DIR / f).read_text()) for f in C_FILES]
    events = friction_model == FRICTION_COULOMB
    frictions = {k: v for k, v in FRICTION_MODELS.items() if events or k != FRICTION_COULOMB}
    signals = [("qa", "rad", "arm angles"), ("qad", "rad/s", "arm speeds"),
               ("qm", "rad", "motor angles (motor side)"), ("qmd", "rad/s", "motor speeds (motor side)")]
    return CModel(
        name=name,
        description="three-axis flexible-joint robot plant (seed 4.44, 4.45), starting at rest in static "
                    "equilibrium at qa0",
        c_sources=sources,
        inputs=[Signal("tau", 3, "N.m", "motor torques")],
        outputs=[Signal(s, 3, unit, doc) for s, unit, doc in signals],
        real_parameters=[RealParameter(p, parameters[p], parameters.units.get(p, "1"), _description(p))
                         for p in PARAM_NAMES]
        + [RealParameter("qa0", tuple(float(v) for v in qa0), "rad", "arm angles of the initial static equilibrium")],
        integer_parameters=[IntegerParameter("motor_form", motor_form, "motor equation", MOTOR_FORMS),
                            IntegerParameter("friction_model", friction_model, "friction model", frictions)],
        states=[f"{s}[{j}]" for s, _, _ in signals for j in (1, 2, 3)],
        n_event_indicators=3 if events else 0,
        modes=[f"slip[{j}]" for j in (1, 2, 3)],
        default_experiment=DefaultExperiment(start=0.0, stop=1.0, step=1e-3, tolerance=1e-6),
        jacobian=True,
    )


def robot_c_model(block) -> CModel:
    """The CModel of a FlexibleRobot block (blocks/robot/plant.py): its parameter vector p_robot
    (overrides and scales applied), qa0, motor_form and friction; the FMU is named after the block."""
    units = load_parameters().units
    parameters = RobotParameters(dict(zip(PARAM_NAMES, (float(v) for v in block.p_robot))), units)
    name = block.name if str(block.name).isidentifier() else "robot"
    return robot_c_model_from(parameters, block.qa0, block.motor_form, block.friction, name)
