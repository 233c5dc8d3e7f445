"""Shared by the compiled Pinocchio kernels: a model passed to C++ as one flat array."""
