#!/usr/bin/env bash
# The README's first command: set up (idempotent, quick when nothing changed), then run the demo.
# Extra arguments go to `vmserv demo` (for example --robot camera, --rebuild, --out DIR).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
bash scripts/setup.sh
exec "${VMSERV_VENV:-$root/.venv}/bin/vmserv" demo --out out/demo "$@"
