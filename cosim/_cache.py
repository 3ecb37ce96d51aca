"""Numba's on-disk cache, keyed by the project's sources.

numba's `cache=True` notices when a function's own file changes, not when a
jitted function it calls (in another module) or a constant it reads does.
Pointing NUMBA_CACHE_DIR at a folder named by a hash of the sources that can
reach compiled code (every file of blocks/, and the files of cosim/ that use
numba) makes such a change start a fresh cache. Must run before numba is
imported.
"""
import hashlib
import os

_PACKAGES = ("cosim", "blocks")


def cache_root():
    """$COSIM_CACHE, or ~/.cache/cosim."""
    return os.environ.get("COSIM_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "cosim")


def sources_digest():
    """Hash of the Python sources that can reach numba-compiled code (names and contents)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    digest = hashlib.sha1()
    for package in _PACKAGES:
        for folder, dirs, files in sorted(os.walk(os.path.join(root, package))):
            dirs[:] = sorted(d for d in dirs if d != "__pycache__")
            for name in sorted(files):
                if name.endswith(".py"):
                    path = os.path.join(folder, name)
                    with open(path, "rb") as fh:
                        text = fh.read()
                    if package == "blocks" or b"numba" in text:
                        digest.update(os.path.relpath(path, root).encode())
                        digest.update(text)
    return digest.hexdigest()[:16]


def configure_numba_cache():
    """Set NUMBA_CACHE_DIR (unless the user did) to the cache of these sources."""
    if "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = os.path.join(cache_root(), "numba", sources_digest())
