"""What a shipped FMU's binary may need of the machine it runs on: the libraries every Linux
has (manylinux_2_28's; auditwheel's policy), for tests/test_portable.py and
tests/test_fmi3_units.py."""

from __future__ import annotations

# a C binary's: libc and its parts, libgcc_s and the dynamic loader
C_BASE_SYSTEM = frozenset(
    {
        "libc.so.6",
        "libm.so.6",
        "libpthread.so.0",
        "libdl.so.2",
        "librt.so.1",
        "libgcc_s.so.1",
        "ld-linux-x86-64.so.2",
    }
)
# a C++ binary's: libstdc++ besides
BASE_SYSTEM = C_BASE_SYSTEM | {"libstdc++.so.6"}
