"""The robot plant as C: generated dynamics, FMI model glue, and its CModel."""
