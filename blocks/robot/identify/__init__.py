"""The robot's identification tools (seed 4.5, 6.1, 7.1), on the engine's generic ones.

friction       friction models 4.52 / 4.53 fitted per axis from constant-speed runs
friction_runs  the constant-speed runs of 4.5.2 simulated on the FlexibleRobot block
two_mass       the two-mass joint model 4.46-4.49 and its grey-box fit; the sampling study of 7.1
cli            the `cosim identify` commands (entry point in the group cosim.commands)
"""
