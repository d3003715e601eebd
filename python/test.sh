#!/usr/bin/env bash
# The Python package's tests: builds `vehpose` into a virtual environment with maturin
# (the workspace's dev profile, so it reuses the cargo build's artifacts where their
# features agree) and runs pytest. Run after `cargo test --workspace`, which builds the
# `vehpose` binary the tests compare against (the tests that need it skip without it).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${VEHPOSE_VENV:-$root/target/python-venv}"
python="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv" || {
        echo "python/test.sh: '$python -m venv' failed (Debian: apt-get install python3-venv)" >&2
        exit 1
    }
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    "maturin>=1.9,<2" "numpy>=1.21" "pytest>=7" "tqdm>=4" "mypy>=1.18"
cd "$root/python"
# The extension should build on the cargo tests' artifacts: warn when a crate's features
# differ between this package's build and the workspace's (see python/Cargo.toml).
features() { cargo tree "$@" -f "{p} [{f}]" --prefix none 2>/dev/null | sed 's/ (\*)//' | sort -u; }
"$venv/bin/python" - <(features -p vehpose-python -e normal,build) <(features --workspace -e normal,build,dev) <<'PY'
import sys
ours, workspace = (set(filter(None, map(str.strip, open(p)))) for p in sys.argv[1:3])
names = {" ".join(l.split()[:2]) for l in workspace}
for line in sorted(ours - workspace):
    if " ".join(line.split()[:2]) in names:
        print(f"python/test.sh: warning: {line} here, but the workspace builds it with other "
              "features: maturin will compile it and its dependents again (python/Cargo.toml)")
PY
VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" "$venv/bin/maturin" develop --quiet
export VEHPOSE_BIN="${VEHPOSE_BIN:-$root/target/debug/vehpose}"
"$venv/bin/python" -m pytest -q "$root/python/tests"
# The type stubs match the extension module, and the Python layer type-checks against them.
"$venv/bin/python" -m mypy.stubtest vehpose._vehpose
"$venv/bin/python" -m mypy --strict vehpose
