#!/usr/bin/env bash
# Install greenhouse_ros and its pinned dependencies into a virtual environment (default .venv).
#   tools/install.sh          runtime dependencies
#   tools/install.sh --ray    plus Ray, for `--executor ray` (requirements-ray.txt)
#   tools/install.sh --test   plus the test tools and Ray
# torch comes first and pinned (requirements.txt), so nothing pulls a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${GREENHOUSE_VENV:-.venv}
with_test=0 with_ray=0
for flag in "$@"; do
  case "$flag" in
    --test) with_test=1 with_ray=1 ;;
    --ray) with_ray=1 ;;
    *) echo "install: unknown option '$flag' (expected --test or --ray)" >&2; exit 2 ;;
  esac
done
python=${PYTHON:-$(command -v python3.11 || command -v python3)}

if [ ! -x "$venv/bin/python" ]; then
  echo "install: creating $venv with $($python --version)" >&2
  "$python" -m venv "$venv"
fi
pip_install() {
  # This machine's pip configuration lists index folders that may not exist; pip warns about
  # each one on every package, which would bury real messages.
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$@" \
    2> >(grep -v 'is ignored: it is neither a file nor a directory' >&2)
}
pip_install "$(grep -E '^torch==' requirements.txt)"
pip_install -r requirements.txt
# l4casadi compiles against the torch installed above, so it cannot be built in isolation;
# cmake 4 needs the policy floor for its CMakeLists (../shared/ENVIRONMENT.md).
if ! "$venv/bin/python" -c 'import l4casadi' 2>/dev/null; then
  echo "install: building l4casadi against torch (about 30 s)" >&2
  pip_install $(grep -v -E '^(#|l4casadi)' requirements-l4casadi.txt)
  CMAKE_POLICY_VERSION_MINIMUM=3.5 pip_install --no-build-isolation \
    "$(grep -E '^l4casadi==' requirements-l4casadi.txt)"
fi
if [ "$with_ray" = 1 ]; then
  pip_install -r requirements-ray.txt
fi
if [ "$with_test" = 1 ]; then
  pip_install -r requirements-test.txt
fi
# PEP 660: with wheel present (l4casadi needs it) pip would otherwise fall back to the
# legacy `setup.py develop`, which rejects the ament script_dir option in setup.cfg.
pip_install --no-deps --no-build-isolation --use-pep517 -e .
echo "install: done ($venv)" >&2
