"""The robot's NI axes over Modbus/TCP (seed 3, 5.4): their register map (ni_axes.toml, for
the engine's HIL block), an emulator with its servo loops on the robot plant, a client.

registers  the map as constants for the emulator and its tests
servo      the axes' position loops on the flexible plant (numba)
emulator   the Modbus/TCP server (`cosim hil-emulator`, entry point in cosim.commands)
client     a small synchronous client of the axes (AxesClient)
process    the emulator as a subprocess on a free loopback port (tests, benchmarks)
"""
import os

NI_AXES_MAP = os.path.join(os.path.dirname(os.path.abspath(__file__)), "ni_axes.toml")
