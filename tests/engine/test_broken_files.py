"""The corpus of broken diagram files in tests/data/broken: each gives its own clear one-line
message naming the file (with the line where there is one), the block and the key."""
import os

import pytest

import cosim
from cosim.errors import CosimError

BROKEN = os.path.join(os.path.dirname(__file__), "..", "data", "broken")

# file -> (line named in the message or None, words the message must contain)
EXPECTED = {
    "unknown_type.toml": (8, ["block 'g'", "unknown block type 'Gian'"]),
    "missing_type.toml": (2, ["block 'src'", "needs a 'type'"]),
    "unknown_parameter.toml": (9, ["block 'g' (Gain)", "unknown parameter 'gain'", "known:", "k,"]),
    "bad_arithmetic.toml": (4, ["block 'g'", "parameter 'value'", "'2 * x'", "not plain arithmetic"]),
    "wrong_unit_dimension.toml": (5, ["block 'step'", "parameter 'step_time'",
                                      "cannot convert 'm' to 's'"]),
    "unknown_unit.toml": (4, ["block 'step'", "parameter 'final'", "unknown unit 'furlong'"]),
    "bad_choice.toml": (6, ["block 'table'", "parameter 'interpolation'", "'linear', 'hold'",
                            "got 'quadratic'"]),
    "not_an_integer.toml": (4, ["block 'g'", "parameter 'n'", "must be an integer", "1.5"]),
    "table_not_increasing.toml": (4, ["block 'table'", "parameter 'time'", "strictly increasing"]),
    "function_not_found.toml": (4, ["block 'f'", "parameter 'function'", "cannot import",
                                    "no_such_function"]),
    "not_a_block_class.toml": (3, ["block 'root'", "module 'math' is not allowed to be imported",
                                   "--allow-import math"]),
    "type_module_missing.toml": (3, ["block 'plant'", "module 'no_such_package.blocks' is not "
                                     "allowed", "entry point in the group 'cosim.blocks'"]),
    "list_item_not_arithmetic.toml": (4, ["block 'm' (Mux)", "parameter 'sizes'", "'two'",
                                          "not plain arithmetic"]),
    "bad_signs.toml": (4, ["block 's'", "parameter 'signs'", "only + and -"]),
    "unit_mismatch.toml": (3, ["unit mismatch", "'speed.y'", "'rad/s'", "'angle.u'", "'rad'"]),
    "size_mismatch.toml": (3, ["'src.y' (3 element(s))", "'g.u' (2 element(s))"]),
    "dtype_mismatch.toml": (3, ["'count.y' is int32", "'g.u' is float64"]),
    "unknown_block_in_wire.toml": (3, ["unknown block 'scr'", "'scr.y'", "blocks: g, src"]),
    "unknown_port.toml": (3, ["block 'src'", "no output 'out'", "its outputs: y"]),
    "index_out_of_range.toml": (3, ["'src.y[4]'", "element 4 is out of range", "has 3"]),
    "index_zero.toml": (3, ["'src.y[0]'", "indices start at 1"]),
    "bad_wire_syntax.toml": (3, ["connection 'src.y => g.u'", "a.y -> b.u"]),
    "no_driver.toml": (None, ["input 'g.u' is not connected"]),
    "two_drivers.toml": (4, ["input 'g.u' has two drivers", "'a.y'", "'b.y'"]),
    "algebraic_loop.toml": (None, ["algebraic loop", "e -> k -> e"]),
    "invalid_toml.toml": (None, ["not a valid TOML file", "line 3"]),
    "unknown_top_key.toml": (2, ["unknown key 'conections'", "connections"]),
    "unknown_setting.toml": (4, ["unknown simulation setting 'tolerance'", "rtol"]),
    "unknown_solver.toml": (3, ["unknown solver 'Euler'", "RK45"]),
    "negative_rtol.toml": (3, ["'rtol' must be a finite number > 0", "-0.001"]),
    "setting_wrong_type.toml": (3, ["'t_end' must be", "'ten seconds'"]),
    "subsystem_file_missing.toml": (2, ["subsystem 'ctrl'", "no_such_controller.toml", "not found"]),
    "subsystem_table_missing.toml": (2, ["subsystem 'ctrl'", "no [subsystems.controller] table",
                                         "defined: pi"]),
    "subsystem_includes_itself.toml": (8, ["subsystem 'again' includes itself"]),
    "subsystem_bad_set.toml": (7, ["subsystem 'ctrl'", "gain.k", "no such inner block parameter"]),
    "subsystem_input_sizes.toml": (8, ["subsystem input 'u' drives inputs of different sizes",
                                       "'a.u' (2)", "'b.u[2]' (1)"]),
    "subsystem_input_not_a_reference.toml": (2, ["input 'e' must name inner inputs", "got 5"]),
    "inputs_not_a_table.toml": (2, ["'inputs' must be a table"]),
    "connection_not_text.toml": (None, ["connection 5 must be"]),
    "subsystem_file_not_text.toml": (4, ["subsystem 'ctrl'", "'file' must be a string, got 5"]),
    "subsystem_set_not_a_table.toml": (5, ["'set' must be a table"]),
    "subsystem_diagram_not_text.toml": (4, ["subsystem 'ctrl'", "'diagram' must be a string"]),
    "division_by_zero.toml": (4, ["block 'g'", "parameter 'k'", "'1/0': division by zero"]),
    "too_many_values.toml": (5, ["block 'pid' (PID)", "parameter 'upper'", "needs 1 value",
                                 "got shape (3,)"]),
    "shapes_do_not_fit.toml": (2, ["block 'step' (Step)", "parameters do not fit together"]),
    "log_unknown_signal.toml": (None, ["unknown block 'plant'", "'plant.y'"]),
    # escapes of issue 12: hostile values, limits, subsystems, imports, names, units, tables
    "deep_nesting.toml": (None, ["values nest too deeply", "at most 32 levels"]),
    "nesting_beyond_limit.toml": (None, ["values nest more than 32 levels"]),
    "huge_expression.toml": (3, ["block 'g' (Gain)", "parameter 'k'", "12001 characters",
                                 "at most 10000"]),
    "deep_expression.toml": (3, ["parameter 'k'", "nests more than 100 levels", "..."]),
    "list_times_number.toml": (4, ["block 'g'", "'[1, 2] * 3'", "numbers, not lists"]),
    "minus_a_list.toml": (4, ["block 'h'", "'-[1, 2]'", "numbers, not lists"]),
    "width_too_large.toml": (4, ["block 'g' (Gain)", "parameter 'n'", "must be <= 1000000",
                                 "9223372036854775807"]),
    "width_not_whole.toml": (1, ["block 'm' (Mux)", "'u2'", "whole number", "got 2.5"]),
    "width_negative.toml": (1, ["block 'dm' (Demux)", "'sizes'", "whole number", "got -1.0"]),
    "width_a_billion.toml": (1, ["block 'mx' (Mux)", "'u1'", "from 0 to 1000000",
                                 "got 1000000000.0"]),
    "unit_exponent_overflow.toml": (4, ["block 'step'", "parameter 'final'",
                                        "exponent 999999999999 of 'm'"]),
    "nan_step_time.toml": (4, ["block 'step'", "parameter 'step_time'", "NaN is not a value"]),
    "nan_sample_offset.toml": (7, ["block 'hold' (ZeroOrderHold)", "parameter 'offset'", "NaN"]),
    "t_end_inf.toml": (3, ["'t_end' must be a finite number > 0", "got inf"]),
    "rtol_nan.toml": (3, ["'rtol' must be a finite number > 0", "got nan"]),
    "rtol_not_below_one.toml": (3, ["'rtol' must be below 1", "got 2.0"]),
    "no_blocks.toml": (None, ["the diagram has no blocks"]),
    "inline_subsystem_includes_itself.toml": (5, ["subsystem 'inner' includes itself",
                                                  "[subsystems.loop]"]),
    "inline_subsystem_chain.toml": (129, ["subsystem 'b'", "nest more than 32 levels"]),
    "subsystem_file_is_a_folder.toml": (1, ["subsystem 'here'", "is not a regular file"]),
    "subsystem_file_outside.toml": (1, ["subsystem 'up'", "lies outside the diagram's folder",
                                        "must lie in it or below"]),
    "block_name_comma.toml": (None, ["block name 'a,b'", "letters, digits or '_'"]),
    "block_name_newline.toml": (None, ["block name 'a\\nb'", "at most 64 characters"]),
    "block_name_too_long.toml": (1, ["block name 'nnnn", "...:", "at most 64 characters"]),
    "type_relative_module.toml": (2, ["block 'rel'", "'.blocks:Plant' is not an import path",
                                      "no leading dots"]),
    "type_empty_module.toml": (2, ["block 'em'", "':Plant' is not an import path"]),
    "type_block_base_class.toml": (2, ["block 'base'",
                                       "'tests.engine.custom_blocks:Block' is not a Block class"]),
    "type_allowed_not_a_block.toml": (2, ["block 'fn'", "two_values' is not a Block class"]),
    "function_module_not_allowed.toml": (3, ["block 'f' (Function)", "parameter 'function'",
                                             "module 'os' is not allowed"]),
    "unknown_unit_both_ends.toml": (3, ["block 'a' (Constant)", "port 'y'",
                                        "unknown unit 'furlongs'"]),
    "convertible_units.toml": (1, ["unit mismatch", "'Pa'", "'kPa'", "convertible",
                                   "Gain with k = 0.001"]),
    "parameter_dimension.toml": (4, ["block 'ref' (Step)", "parameter 'final'",
                                     "cannot convert 'm' to 'rad/s'"]),
    "integrator_units.toml": (1, ["block 'int' (Integrator)", "'rad' is not the input unit 'm/s' "
                                  "times s"]),
    "metrics_not_a_table.toml": (None, ["[metrics] must be a table", "got int"]),
    "metrics_unknown_key.toml": (4, ["[metrics]", "unknown key 'tolerance'", "known: kind"]),
    "metrics_unknown_signal.toml": (4, ["[metrics] signal", "no signal 'plant.y'"]),
    "metrics_not_logged.toml": (9, ["[metrics] reference", "'d.y' is not logged"]),
    "figures_unknown_kind.toml": (4, ["[figures]", "unknown kind 'bode'", "joint_step"]),
    "figures_unknown_signal.toml": (4, ["[figures]", "no signal 'c.z'", "has no output 'z'"]),
    "figures_default_not_logged.toml": (6, ["[figures] reference (default of kind joint_step)",
                                            "no signal 'planner.y'"]),
    "figures_compare_outside.toml": (7, ["[figures] compare: '../../sweeps/msd.toml' lies outside "
                                         "the diagram's folder"]),
    "figures_compare_missing.toml": (7, ["[figures] compare: 'no_such_diagram.toml': no such "
                                         "diagram file"]),
    # issue 24: coupling settings follow one rule (finite, in their documented ranges)
    "coupling_tolerance_nan.toml": (3, ["coupling tolerance must be 0", "from 1e-14 to below 1",
                                        "got nan"]),
    "coupling_iterations_inf.toml": (1, ["coupling max_iterations", "from 1 to 1000", "got inf"]),
}


def test_every_broken_file_has_an_expectation():
    assert sorted(f for f in os.listdir(BROKEN) if f.endswith(".toml")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_broken_file_message(name):
    line, words = EXPECTED[name]
    path = os.path.join(BROKEN, name)
    with pytest.raises(CosimError) as info:
        cosim.load(path).compile(fast=False)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(path + (f":{line}: " if line else ":")), message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"


def test_the_messages_are_all_different():
    messages = set()
    for name in EXPECTED:
        try:
            cosim.load(os.path.join(BROKEN, name)).compile(fast=False)
        except CosimError as exc:
            messages.add(str(exc).split(": ", 1)[1])
    assert len(messages) == len(EXPECTED)
