#!/usr/bin/env bash
# Installs what is missing, builds (scripts/setup.sh) and runs `lucent demo`, the main job on
# the built-in default. Arguments go to `lucent demo` (see `lucent demo --help`). The set-up's
# output goes to stderr, so stdout holds only what the demo prints.
# Environment: as scripts/setup.sh (LUCENT_BUILD_DIR, LUCENT_JOBS, LUCENT_SKIP_INSTALL).
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."

scripts/setup.sh >&2
exec "${LUCENT_BUILD_DIR:-build}/apps/lucent" demo "$@"
