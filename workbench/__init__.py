"""cpmpc-workbench: design workbench for Capture-Point MPC walking controllers."""

__version__ = "0.1.0"
