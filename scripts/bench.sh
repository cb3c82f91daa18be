#!/usr/bin/env bash
# Runs the standard benchmark set (`lucent bench --set standard`, issue 6): synthetic sweeps of
# four scenes at two field sizes (cached under the output directory), the grid of fit settings
# and configs/fit's presets over them, the scaling curves and the scipy baseline
# (scripts/scipy_fit.py). Writes bench-out/bench.csv, scaling.csv, scipy.csv, bench.md and
# bench.png (held-out error against fit time, Pareto front and presets marked); the tables also
# go to stdout. 13 minutes on the shared 2-core machine at load 7-8 the first time (the sweeps
# are then cached; docs/performance.md).
# Arguments go to `lucent bench` (e.g. --out DIR, --threads N).
# Environment: as scripts/setup.sh (LUCENT_BUILD_DIR, LUCENT_JOBS, LUCENT_SKIP_INSTALL);
# LUCENT_BINARY runs that binary instead and skips the set-up.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."

if [[ -z "${LUCENT_BINARY:-}" ]]; then
  scripts/setup.sh >&2
  LUCENT_BINARY="${LUCENT_BUILD_DIR:-build}/apps/lucent"
fi

# The baseline needs Debian's python3-scipy and python3-h5py: the system Python has them even
# when another python3 comes first on PATH.
python=""
for candidate in /usr/bin/python3 python3; do
  if "${candidate}" -c "import numpy, scipy.optimize, h5py" 2>/dev/null; then
    python="${candidate}"
    break
  fi
done
scipy_args=(--scipy scripts/scipy_fit.py --python "${python}")
if [[ -z "${python}" ]]; then
  echo "bench.sh: no python3 with numpy, scipy and h5py: the scipy baseline is left out" >&2
  scipy_args=(--scipy "")
fi

exec "${LUCENT_BINARY}" bench --set standard --out bench-out --presets configs/fit \
  "${scipy_args[@]}" "$@"
