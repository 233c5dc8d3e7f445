"""The build backend: scikit-build-core, asking for what the wheel's own build imports only when
a wheel is built.

A binary wheel runs CMakeLists.txt, which builds the shipped FMUs and the compiled kernels with
the project's builder (``python -m cosim.app.prebuild``): that needs Pinocchio's and Eigen's
headers, FMI's headers (fmpy), the robot file's reader and sympy (the generated dynamics). An
editable install and an sdist build nothing, so they need scikit-build-core alone."""

from scikit_build_core import build as _scikit_build
from scikit_build_core.build import *  # noqa: F401,F403  (the PEP 517 hooks)

WHEEL_BUILD_REQUIRES = [
    "numpy>=1.24",
    "scipy>=1.10",
    "pin>=4.1",
    "cmeel-eigen>=3.4",
    "fmpy>=0.3.20",
    "pydantic>=2.5",
    "ruamel.yaml>=0.18",
    "sympy>=1.12",
]


def get_requires_for_build_wheel(config_settings=None):
    return [*_scikit_build.get_requires_for_build_wheel(config_settings), *WHEEL_BUILD_REQUIRES]
