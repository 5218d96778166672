"""The model: LIPM / capture-point dynamics, walks, support polygons, the CP reference.

Pure numpy, SI units (documented per function); imports no other layer of the workbench.
"""
