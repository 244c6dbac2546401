#!/usr/bin/env bash
# make setup: a virtual environment with gaitsim installed editable (its C extensions compiled) and
# its generate, test and bench extras. pip and setuptools talk a lot (index locations this machine
# does not have, experimental-configuration notices, the editable-install notice): all of it goes
# to the log, and the screen gets what was installed and how long it took, or the failing step
# with the end of the log.
set -uo pipefail
python="${1:-python3}"
venv="${2:-.venv}"
extras="${3:-generate,test,bench}"
log="$venv/setup.log"
start=$(date +%s)

fail() {
    echo "gaitsim set-up failed: $1 (exit $2). The last lines of $log:" >&2
    tail -n 40 "$log" >&2
    exit 1
}

if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv" || { echo "gaitsim set-up failed: '$python -m venv $venv' did not work" >&2; exit 1; }
fi
: > "$log"
echo "gaitsim set-up: installing gaitsim (editable; compiling its C extensions) with the extras" \
     "[$extras] into $venv; details in $log"
step() {
    local what="$1"; shift
    echo "+ $*" >> "$log"
    "$@" >> "$log" 2>&1 || fail "$what" "$?"
}
step "upgrading pip" "$venv/bin/python" -m pip install --upgrade pip
step "installing the build tools" "$venv/bin/python" -m pip install "setuptools>=77" "Cython>=3.0.11" wheel
step "installing gaitsim" "$venv/bin/python" -m pip install --no-build-isolation -e ".[$extras]"
versions=$("$venv/bin/python" - <<'PY' 2>> "$log"
import platform
from importlib.metadata import PackageNotFoundError, version
found = []
for name in ("gaitsim", "numpy", "scipy", "matplotlib", "sympy", "Cython"):
    try:
        found.append(f"{name} {version(name)}")
    except PackageNotFoundError:
        pass
print(f"Python {platform.python_version()}, " + ", ".join(found))
PY
) || fail "reading the installed versions" "$?"
echo "gaitsim set-up: done in $(( $(date +%s) - start )) s ($versions)"
