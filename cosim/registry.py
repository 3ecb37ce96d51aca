"""Block types by name: built-in names, or `package.module:Class` import paths."""
import importlib

from .block import Block
from .errors import DiagramError

# Built-in type names -> "module:Class"; imported only when used, to keep start-up fast.
BUILTIN = {
    "Constant": "cosim_blocks.sources:Constant",
    "Step": "cosim_blocks.sources:Step",
    "Ramp": "cosim_blocks.sources:Ramp",
    "Sine": "cosim_blocks.sources:Sine",
    "FromTable": "cosim_blocks.sources:FromTable",
    "Gain": "cosim_blocks.math:Gain",
    "Sum": "cosim_blocks.math:Sum",
    "Product": "cosim_blocks.math:Product",
    "Saturation": "cosim_blocks.math:Saturation",
    "Mux": "cosim_blocks.math:Mux",
    "Demux": "cosim_blocks.math:Demux",
    "Function": "cosim_blocks.math:Function",
    "Integrator": "cosim_blocks.continuous:Integrator",
    "StateSpace": "cosim_blocks.continuous:StateSpace",
    "TransferFunction": "cosim_blocks.continuous:TransferFunction",
    "Derivative": "cosim_blocks.continuous:Derivative",
    "PID": "cosim_blocks.continuous:PID",
    "ZeroOrderHold": "cosim_blocks.discrete:ZeroOrderHold",
    "UnitDelay": "cosim_blocks.discrete:UnitDelay",
    "DiscretePID": "cosim_blocks.discrete:DiscretePID",
    "FlexibleRobot": "cosim_blocks.robot.plant:FlexibleRobot",
    "ReferenceGenerator": "cosim_blocks.robot.refgen:ReferenceGenerator",
    "JointController": "cosim_blocks.robot.controller:JointController",
    "ForwardKinematics": "cosim_blocks.robot.kinematics:ForwardKinematics",
    "TrajectoryPlanner": "cosim_blocks.robot.planner:TrajectoryPlanner",
    "TypedConstant": "cosim_blocks.logic:TypedConstant",
    "TypedStep": "cosim_blocks.logic:TypedStep",
    "DataTypeConversion": "cosim_blocks.logic:DataTypeConversion",
    "Compare": "cosim_blocks.logic:Compare",
    "Logic": "cosim_blocks.logic:Logic",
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
