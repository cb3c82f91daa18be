#!/usr/bin/env bash
# Installs what is missing, builds (scripts/setup.sh) and runs every test through ctest.
# Extra arguments go to ctest, e.g. `scripts/test.sh -R model/`.
# Environment: as scripts/setup.sh (LUCENT_BUILD_DIR, LUCENT_JOBS, LUCENT_SKIP_INSTALL).
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."

scripts/setup.sh
ctest --test-dir "${LUCENT_BUILD_DIR:-build}" --output-on-failure -j"${LUCENT_JOBS:-2}" "$@"
