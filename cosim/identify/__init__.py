"""Identification and control design for the robot (seed 4.5, 6.1, 7.1, 1.2).

friction   friction models 4.52 / 4.53 fitted per axis from constant-speed runs
two_mass   the two-mass joint model 4.46-4.49 and its grey-box fit; the sampling study of 7.1
linearize  linearization of functions, of the robot plant and of diagrams; joint-loop margins, Bode plots
tune       PID tuning of the JointController to the overshoot / stationary-error requirements
cli        the `cosim identify`, `cosim linearize` and `cosim tune` commands
"""
