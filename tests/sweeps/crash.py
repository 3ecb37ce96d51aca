"""A Function block's callable that ends its process, to test sweeps whose runs kill their worker."""
import os


def probe(t, u):
    """Pass u through; u = 1 ends the process, u = 2 ends it once (marker file $COSIM_TEST_CRASH_MARKER)."""
    if u[0] == 1.0:
        os._exit(13)
    if u[0] == 2.0:
        marker = os.environ["COSIM_TEST_CRASH_MARKER"]
        if not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(13)
    return u
