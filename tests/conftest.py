"""Loaded by pytest before any test module: importing ``runners`` first pins
the numerical code paths (runners/numerics.py) before a test module's own
torch code runs its first kernel, which would fix ATen's choice for the
whole process on a machine whose best path is not the pinned one."""
import runners  # noqa: F401
