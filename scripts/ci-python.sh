#!/usr/bin/env bash
# CI for the Python package (python/): lint the binding crate, build and install it into a
# virtual environment the way a user does (`pip install ./python`), then run its pytest suite,
# which compares every Python result with the CLI's on the shipped data, runs the Dask
# scale-out on a LocalCluster of 2 worker processes, the pandas/Parquet readers, the
# scikit-learn estimator and the hostile-input rows of issue 20.
#
#   scripts/ci-python.sh            # venv in target/py-venv (kept: later runs are warm)
#   PY_VENV=/tmp/v ACTIONSPOT_BIN=target/debug/actionspot scripts/ci-python.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TERM_COLOR=never

venv=${PY_VENV:-target/py-venv}
python=${PYTHON:-python3}

echo "ci-python: cargo clippy -p actionspot-py"
cargo clippy -p actionspot-py --all-targets -- -D warnings

# The suite runs the CLI for the reference answers: the release binary .ci/run builds, else
# one built here.
bin=${ACTIONSPOT_BIN:-target/release/actionspot}
if [ ! -x "$bin" ]; then
  echo "ci-python: building $bin"
  cargo build --release --bin actionspot
fi
ACTIONSPOT_BIN=$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")
export ACTIONSPOT_BIN

if [ ! -x "$venv/bin/python" ]; then
  echo "ci-python: creating $venv"
  "$python" -m venv "$venv"
fi
venv=$(cd "$venv" && pwd)
# pandas, pyarrow (writes the Parquet test files) and scikit-learn: without them their tests
# would be skipped, so CI installs them.
echo "ci-python: pip install maturin numpy pytest dask distributed pandas pyarrow scikit-learn"
"$venv/bin/pip" install -q --disable-pip-version-check maturin numpy pytest dask distributed \
  pandas pyarrow scikit-learn
echo "ci-python: pip install ./python"
"$venv/bin/pip" install -q --disable-pip-version-check ./python

# From the root: in python/ the source package would shadow the installed one.
echo "ci-python: pytest python/tests"
set +e
"$venv/bin/python" -m pytest -q python/tests
rc=$?
set -e
# pytest exits 5 when it collected no tests: a suite that silently vanished is a failure
# here, not a pass.
if [ "$rc" -eq 5 ]; then
  echo "ci-python: pytest collected no tests (python/tests missing or broken)" >&2
  exit 1
fi
exit "$rc"
