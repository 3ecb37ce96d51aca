"""An FMU block keeps its binary loaded between runs (fmpy's load costs milliseconds: it was most
of a short run's time with an FMU): a healthy run frees its instance but not the library, and
the next run instantiates the same library again, with the same rows; FMI 2 and 3, ME and CS."""
import numpy as np
import pytest

from .test_fmu_compiled import _loop, pendulums  # noqa: F401  (the fixture)


@pytest.mark.parametrize("interface", ["me", "cs"])
@pytest.mark.parametrize("fmi", [2, 3])
def test_a_second_run_instantiates_the_library_the_first_left_loaded(pendulums, fmi, interface):
    d = _loop(pendulums[(fmi, False)], interface=interface, step=0.01)
    first = d.simulate(t_end=0.5)
    block = d.blocks["p"]
    loaded = block._loaded
    assert loaded is not None and block._instance is None
    second = d.simulate(t_end=0.5)
    assert block._loaded is loaded            # not loaded again
    for name in ("p.y", "integ.y"):
        np.testing.assert_array_equal(first[name], second[name])


def test_a_new_setup_unloads_the_kept_library(pendulums):
    """A block set up again (e.g. another path) loads its binary anew."""
    d = _loop(pendulums[(2, False)], interface="me")
    d.simulate(t_end=0.1)
    block = d.blocks["p"]
    kept = block._loaded
    block.setup()                              # its probe of the initial states loads it again
    assert kept is not None and block._loaded is not kept
