#!/usr/bin/env bash
# Install with the test tools, then run the whole test suite (slow tests included).
set -euo pipefail
cd "$(dirname "$0")/.."
tools/install.sh --test
exec "${GREENHOUSE_VENV:-.venv}/bin/python" -m pytest "$@"
