"""The model: LIPM / capture-point dynamics, walks, support polygons, the CP reference.

Pure numpy, SI units (documented per function). Imports nothing else of the workbench but the
base module `workbench.errors`.
"""
