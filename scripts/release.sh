#!/usr/bin/env bash
# A release into dist/: the sdist, and the binary wheel built from that sdist (so the sdist is
# known to build), tagged manylinux_2_28 by auditwheel and checked by it. Needs the release
# extra: .venv/bin/pip install -e ".[release]" (PYTHON=... to use another interpreter).
set -euo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-.venv/bin/python}
export PATH="$(dirname "$python"):$PATH"  # auditwheel runs patchelf from there
rm -rf dist/raw
"$python" -m build --outdir dist/raw .
"$python" -m auditwheel repair --plat manylinux_2_28_x86_64 -w dist dist/raw/*.whl
mv dist/raw/*.tar.gz dist/
rm -rf dist/raw
"$python" -m auditwheel show dist/*.whl
ls -l dist/
