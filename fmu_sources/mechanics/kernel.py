"""The mechanics unit's compiled step (``mechanics.cpp`` next to this file), through ctypes.

One call per communication step does what :class:`cosim.mechanics.Mechanics` (the numpy
reference path) and :class:`fmu_sources.mechanics.MechanicsSlave` do in Python: the Rosenbrock
step implicit in the drivetrain's torque slopes, then the outputs (poses, flange ZYZ, energies,
work), read from and written to the slave's Real array.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from fmu_sources.pinocchio_common.model_arrays import model_arrays

SOURCES = ("mechanics/mechanics.cpp",)  # relative to fmu_sources/
# the drivetrain's friction law handed over (cosim.mechanics.FrictionLaw), one array each
FRICTION_LAW = ("friction_T_brk", "friction_w_brk", "friction_T_C", "friction_f_v")
ABI_VERSION = 4
# the variables the kernel reads and writes, in the order of its Offset enum; an array by its
# first element, and the link poses (link<k>_pos, link<k>_quat, k = 1..n) as one block
VARIABLES = ("tau_j", "dtau_dq", "dtau_dqd", "f_ext", "q", "qd", "qdd", "ee_pos", "ee_zyz",
             "link1_pos", "e_kin", "e_rotor", "e_pot", "w_joint", "w_ext",
             *FRICTION_LAW)
# the outputs the front end's step (native_step) writes; mech_outputs writes the others
STEP_OUTPUTS = ("q", "qd", "w_joint", "w_ext")
SOLVER_CODES = {"ros34pw2": 0, "ros2": 1, "linear_implicit_euler": 2}
OK, SINGULAR, NONFINITE, STEP_UNDERFLOW = 0, 1, 2, 3

_double_p = ctypes.POINTER(ctypes.c_double)


class KernelError(RuntimeError):
    """The compiled kernel could not be loaded or refused the model."""


class MechanicsKernel:
    """The compiled step of one pin.Model (revolute-z joints, as cosim.robot.pinocchio_model
    builds them) with its flange frame ``flange``."""

    def __init__(self, library: Path, model, flange: str = "flange"):
        try:
            lib = ctypes.CDLL(str(library))
        except OSError as exc:
            raise KernelError(f"cannot load the mechanics kernel {library}: {exc}") from None
        if lib.mech_abi_version() != ABI_VERSION or lib.mech_n_offsets() != len(VARIABLES):
            raise KernelError(f"{library}: built from another version of mechanics.cpp "
                              f"(ABI {lib.mech_abi_version()}, expected {ABI_VERSION})")
        lib.mech_create.restype = ctypes.c_void_p
        lib.mech_create.argtypes = [_double_p, ctypes.c_int, ctypes.c_int, _double_p,
                                    ctypes.c_char_p, ctypes.c_int]
        lib.mech_destroy.argtypes = [ctypes.c_void_p]
        lib.mech_bind.argtypes = [ctypes.c_void_p, _double_p, ctypes.POINTER(ctypes.c_int),
                                  ctypes.c_int, ctypes.c_int]
        lib.mech_start.argtypes = [ctypes.c_void_p, _double_p, _double_p]
        lib.mech_step.argtypes = [ctypes.c_void_p, ctypes.c_double]
        lib.mech_step.restype = ctypes.c_int
        lib.mech_set_tolerance.argtypes = [ctypes.c_void_p, ctypes.c_double]
        lib.mech_substep_count.argtypes = [ctypes.c_void_p]
        lib.mech_substep_count.restype = ctypes.c_long
        self._lib = lib
        self._do_step = ctypes.cast(lib.mech_do_step, ctypes.c_void_p).value
        self._outputs = ctypes.cast(lib.mech_outputs, ctypes.c_void_p).value
        if not model.existFrame(flange):
            raise KernelError(f"the Pinocchio model has no frame {flange!r}")
        frame = model.frames[model.getFrameId(flange)]
        arrays = model_arrays(model)  # ValueError naming a joint that is not revolute-z
        placement = np.concatenate([frame.placement.rotation.ravel(),
                                    frame.placement.translation])
        error = ctypes.create_string_buffer(512)
        self._handle = lib.mech_create(_pointer(arrays), arrays.size, int(frame.parentJoint),
                                       _pointer(placement), error, len(error))
        if not self._handle:
            raise KernelError(f"mechanics kernel: {error.value.decode()}")
        self.nv = model.nv
        self._reals = None

    def substep_count(self) -> int:
        """Sub-steps tried under error control (with a friction law) since the start."""
        return int(self._lib.mech_substep_count(self._handle))

    def set_tolerance(self, tolerance: float) -> None:
        """The error tolerance of the sub-steps taken with a friction law, per second of
        communication step (0: fixed sub-steps)."""
        self._lib.mech_set_tolerance(self._handle, float(tolerance))

    def bind(self, reals: np.ndarray, offsets: list[int], solver: str, substeps: int) -> None:
        """Read inputs from and write outputs to ``reals`` (float64, C-contiguous; kept alive
        here) at ``offsets`` (one per name in VARIABLES)."""
        if reals.dtype != np.float64 or not reals.flags.c_contiguous:
            raise ValueError("reals must be a C-contiguous float64 array")
        if len(offsets) != len(VARIABLES):
            raise ValueError(f"expected {len(VARIABLES)} offsets ({', '.join(VARIABLES)}), "
                             f"got {len(offsets)}")
        n = self.nv
        sizes = (n, n, n, 6, n, n, n, 3, 3, 7 * n, 1, 1, 1, 1, 1, n, n, n, n)  # it uses these
        for name, offset, size in zip(VARIABLES, offsets, sizes):
            if not 0 <= offset <= reals.size - size:
                raise ValueError(f"{name}: offset {offset} + {size} values outside the Real "
                                 f"array of {reals.size}")
        if solver not in SOLVER_CODES:
            raise ValueError(f"unknown solver {solver!r}; expected one of "
                             f"{', '.join(SOLVER_CODES)}")
        self._reals = reals
        self._offsets = (ctypes.c_int * len(offsets))(*offsets)
        self._lib.mech_bind(self._handle, _pointer(reals), self._offsets, SOLVER_CODES[solver],
                            int(substeps))
        step, handle = self._lib.mech_step, self._handle
        self.step = lambda h: step(handle, h)  # one ctypes call per step

    def native_step(self) -> tuple[int, int, int]:
        """(address of ``int mech_do_step(void *handle, double t, double h)``, handle, address
        of ``int mech_outputs(void *handle)``) for a front end that calls the step itself
        (after :meth:`bind`; the kernel must outlive those calls). That step writes q, qd and
        the work (STEP_OUTPUTS); ``mech_outputs`` writes the other outputs of the last step,
        for when they are read."""
        if self._reals is None:
            raise RuntimeError("bind() the kernel to the slave's Real array first")
        return self._do_step, self._handle, self._outputs

    def start(self, q0: np.ndarray, qd0: np.ndarray) -> None:
        """Set the state, zero the work and write the outputs at the start time."""
        q0 = np.ascontiguousarray(q0, dtype=float)
        qd0 = np.ascontiguousarray(qd0, dtype=float)
        if q0.shape != (self.nv,) or qd0.shape != (self.nv,):
            raise ValueError(f"q0 and qd0 must have shape ({self.nv},), got {q0.shape} and "
                             f"{qd0.shape}")
        self._lib.mech_start(self._handle, _pointer(q0), _pointer(qd0))

    def step(self, h: float) -> int:  # replaced by bind()
        """Advance one communication step of ``h`` s and write every output; OK, SINGULAR,
        NONFINITE or STEP_UNDERFLOW (on an error the state and the outputs stay as they
        were)."""
        raise RuntimeError("bind() the kernel to the slave's Real array first")

    def __del__(self):
        handle, self._handle = getattr(self, "_handle", None), None
        if handle:
            self._lib.mech_destroy(handle)


def _pointer(array: np.ndarray):
    return array.ctypes.data_as(_double_p)
