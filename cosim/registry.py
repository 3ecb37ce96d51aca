"""Block types by name: built-in names, or `package.module:Class` import paths."""
import importlib

from .block import Block
from .errors import DiagramError

# Built-in type names -> "module:Class"; imported only when used, to keep start-up fast.
BUILTIN = {
    "Constant": "blocks.sources:Constant",
    "Step": "blocks.sources:Step",
    "Ramp": "blocks.sources:Ramp",
    "Sine": "blocks.sources:Sine",
    "FromTable": "blocks.sources:FromTable",
    "Gain": "blocks.math:Gain",
    "Sum": "blocks.math:Sum",
    "Product": "blocks.math:Product",
    "Saturation": "blocks.math:Saturation",
    "Mux": "blocks.math:Mux",
    "Demux": "blocks.math:Demux",
    "Function": "blocks.math:Function",
    "Integrator": "blocks.continuous:Integrator",
    "StateSpace": "blocks.continuous:StateSpace",
    "TransferFunction": "blocks.continuous:TransferFunction",
    "Derivative": "blocks.continuous:Derivative",
    "PID": "blocks.continuous:PID",
    "ZeroOrderHold": "blocks.discrete:ZeroOrderHold",
    "UnitDelay": "blocks.discrete:UnitDelay",
    "DiscretePID": "blocks.discrete:DiscretePID",
    "FlexibleRobot": "blocks.robot.plant:FlexibleRobot",
    "ReferenceGenerator": "blocks.robot.refgen:ReferenceGenerator",
    "JointController": "blocks.robot.controller:JointController",
    "ForwardKinematics": "blocks.robot.kinematics:ForwardKinematics",
    "TrajectoryPlanner": "blocks.robot.planner:TrajectoryPlanner",
    "FMU": "cosim.fmi.block:FMU",
    "HIL": "cosim.hil.block:HIL",
}


def resolve(type_name):
    """The Block class for a type name; DiagramError if there is none."""
    target = BUILTIN.get(type_name, type_name)
    if ":" not in target:
        raise DiagramError(f"unknown block type '{type_name}' (see `cosim blocks`, "
                           f"or give an import path 'package.module:Class')")
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise DiagramError(f"block type '{type_name}': cannot import '{module_name}' ({exc})") from None
    cls = getattr(module, attr, None)
    if not (isinstance(cls, type) and issubclass(cls, Block)):
        raise DiagramError(f"block type '{type_name}': '{target}' is not a Block class")
    return cls


def available():
    """Every built-in type name whose module imports here, with its class."""
    found = {}
    for name in BUILTIN:
        try:
            found[name] = resolve(name)
        except DiagramError:
            continue
    return found
