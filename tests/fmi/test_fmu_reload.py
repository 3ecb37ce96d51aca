"""An FMU block keeps its binary loaded between runs (fmpy's load costs about 7 ms: a third of
the joint step's run with the robot FMU): a healthy run frees its instance but not the library,
the next run instantiates the same library again, with the same rows (FMI 2 and 3, ME and CS),
and the library is unloaded with its block."""
import gc

import numpy as np
import pytest

from .test_fmu_compiled import _loop, pendulums  # noqa: F401  (the fixture)


@pytest.mark.parametrize("interface", ["me", "cs"])
@pytest.mark.parametrize("fmi", [2, 3])
def test_a_second_run_instantiates_the_library_the_first_left_loaded(pendulums, fmi, interface):
    d = _loop(pendulums[(fmi, False)], interface=interface, step=0.01)
    first = d.simulate(t_end=0.5)
    block = d.blocks["p"]
    loaded = block._loaded[0]                 # the fmpy FMU, its library loaded
    assert block._instance is None
    second = d.simulate(t_end=0.5)
    assert block._loaded[0] is loaded         # not loaded again
    for name in ("p.y", "integ.y"):
        np.testing.assert_array_equal(first[name], second[name])


def test_a_new_setup_unloads_the_kept_library(pendulums):
    """A block set up again (e.g. another path) loads its binary anew."""
    d = _loop(pendulums[(2, False)], interface="me")
    d.simulate(t_end=0.1)
    block = d.blocks["p"]
    kept = block._loaded[0]
    block.setup()                              # its probe of the initial states loads it again
    assert block._loaded[0] is not kept


def test_the_kept_library_is_unloaded_with_its_block(pendulums):
    d = _loop(pendulums[(2, False)], interface="me")
    d.simulate(t_end=0.1)
    unload = d.blocks["p"]._loaded[1]
    assert unload.alive
    del d
    gc.collect()
    assert not unload.alive                    # it ran: fmpy's freeLibrary
