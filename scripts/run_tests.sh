#!/usr/bin/env bash
# The whole test suite on a fresh machine: set-up, lint, C++ tests (ctest), Python tests (pytest).
#   bash scripts/run_tests.sh            every test (what CI runs)
#   bash scripts/run_tests.sh --fast     lint, ctest and the Python tests not marked slow
# Other arguments go to pytest (bash scripts/run_tests.sh --fast -k store).
# pytest runs on VMSERV_TEST_WORKERS processes (pytest-xdist, a test file a worker at a time);
# the default is the machine's cores, at most 4; 1 runs it in this process.
set -euo pipefail
fast=()
if [[ ${1:-} == --fast ]]; then
  fast=(-m "not slow")
  shift
fi
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
bash scripts/setup.sh
venv=${VMSERV_VENV:-$root/.venv}
export PATH="$venv/bin:$PATH"
echo "== lint: ruff, clang-format"
ruff check python tests benchmarks examples
ruff format --check python tests benchmarks examples
find cpp bindings tests/cpp -name '*.cpp' -o -name '*.hpp' | sort | xargs clang-format --dry-run --Werror
echo "== C++ tests (ctest)"
build_dir=build/py  # pyproject.toml: tool.scikit-build.build-dir
ctest --test-dir "$build_dir" --output-on-failure -j2
workers=${VMSERV_TEST_WORKERS:-$(( $(nproc) < 4 ? $(nproc) : 4 ))}
parallel=()
if (( workers > 1 )); then
  parallel=(-n "$workers" --dist loadfile)
fi
echo "== Python tests (pytest, $workers process(es))"
python -m pytest -q "${parallel[@]}" "${fast[@]}" "$@"
