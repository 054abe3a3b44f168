#!/usr/bin/env bash
# Creates the benchmark's own virtual environment (default bench/.venv, or $HJSPAR_BENCH_VENV) with
# hj_reachability + jax (CPU) pinned by bench/requirements-hj.txt and hjspar built from this source
# tree, for bench/bench_vs_hj_reachability.py. The venv sees the system's site-packages, so numpy,
# torch etc. already installed there are reused; on a machine without them pip installs them.
# Rerun after changing the C++ core: it reinstalls hjspar from the tree.
set -euo pipefail

bench_dir=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(dirname "$bench_dir")
venv=${HJSPAR_BENCH_VENV:-$bench_dir/.venv}
python=${PYTHON:-python3}

if [[ ! -x "$venv/bin/python" ]]; then
  "$python" -m venv --system-site-packages "$venv"
fi
pip=("$venv/bin/python" -m pip)

# torch is an hjspar dependency: pin it first, since an unpinned torch pulls a CUDA build.
"${pip[@]}" install torch==2.13.0
"${pip[@]}" install -r "$bench_dir/requirements-hj.txt"
# hjspar itself, built from the tree (Release, -march=native: the benchmark measures this machine).
# Uninstalling first makes a rerun rebuild it even though its version did not change.
"${pip[@]}" uninstall -y hjspar >/dev/null 2>&1 || true
if [[ ! -f "$root/README.md" ]]; then
  echo "setup_env.sh: $root/pyproject.toml names README.md as the readme but the tree has none," \
       "so pip cannot build hjspar from it. hj_reachability is installed; run the benchmark on the" \
       "development build instead (PYTHONPATH=python, see bench/README.md)." >&2
  exit 1
fi
# HJSPAR_BUILD_PYTHON is set explicitly: CMakeLists.txt defaults it to ${SKBUILD}, which
# scikit-build-core sets to 2, and option() takes 2 as OFF, so a plain `pip install .` would
# install hjspar without its compiled core.
"${pip[@]}" install -C cmake.define.HJSPAR_BUILD_PYTHON=ON "$root"

"$venv/bin/python" - <<'PY'
import hj_reachability, hjspar, jax
from hjspar._native import core  # fails loudly if the wheel lacks the compiled core
print(f"hj_reachability {hj_reachability.__version__}, jax {jax.__version__} on {jax.devices()}, "
      f"hjspar {hjspar.__version__} from {hjspar.__file__}")
PY
echo "benchmark environment ready: $venv"
