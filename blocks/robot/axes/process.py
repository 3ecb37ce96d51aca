"""The axes emulator as a separate process on a free loopback port (tests, benchmarks)."""
import socket
import subprocess
import sys
import time

HOST = "127.0.0.1"
START_TIMEOUT_S = 90.0   # first start compiles the plant with numba
LIFETIME_S = 300.0       # the emulator ends itself after this, whatever happens


def free_port():
    """A TCP port on the loopback interface that nobody listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def _accepts(port):
    try:
        with socket.create_connection((HOST, port), timeout=0.2):
            return True
    except OSError:
        return False


class Emulator:
    """A running `python -m cosim_blocks.robot.axes.emulator` process, its output in a log file."""

    def __init__(self, log_dir, port=None, args=()):
        self.port = port or free_port()
        self.log_path = log_dir / f"emulator-{self.port}-{time.monotonic_ns()}.log"
        self._log = open(self.log_path, "w")
        cmd = [sys.executable, "-m", "cosim_blocks.robot.axes.emulator", "--host", HOST,
               "--port", str(self.port), "--duration-s", str(LIFETIME_S), *map(str, args)]
        self.process = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + START_TIMEOUT_S
        while not _accepts(self.port):
            if self.process.poll() is not None:
                raise RuntimeError(f"emulator exited with {self.process.returncode}:\n"
                                   f"{self.log()}")
            if time.monotonic() > deadline:
                self.kill()
                raise RuntimeError(f"emulator did not accept connections:\n{self.log()}")
            time.sleep(0.05)

    def log(self):
        self._log.flush()
        return self.log_path.read_text()

    def kill(self):
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)
        self._log.close()
