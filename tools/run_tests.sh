#!/usr/bin/env bash
# Runs the whole test suite in the environment of tools/env.sh (sourced by make).
set -uo pipefail
cd "$(dirname "$0")/.."
python -m pytest tests -q -p no:cacheprovider "$@"
rc=$?
# pytest exits 5 when it collected nothing: that is a failure here, never a pass.
exit $rc
