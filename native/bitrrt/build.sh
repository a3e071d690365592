#!/usr/bin/env sh
# Build simulation/planning/_bitrrt*.so: OMPL's C++ BiTRRT for Python (needs Debian libompl-dev + pybind11).
# Usage: native/bitrrt/build.sh [python]   (default python: .venv/bin/python, else python3)
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
py=${1:-}
if [ -z "$py" ]; then
  if [ -x "$root/.venv/bin/python" ]; then py="$root/.venv/bin/python"; else py=python3; fi
fi
suffix=$("$py" -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))')
pyinc=$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
pbinc=$("$py" -c 'import pybind11; print(pybind11.get_include())' 2>/dev/null || echo /usr/include)
omplinc=$(ls -d /usr/include/ompl-* 2>/dev/null | sort | tail -n 1)
[ -n "$omplinc" ] || { echo "OMPL headers not found: apt-get install libompl-dev" >&2; exit 1; }
out="$root/simulation/planning/_bitrrt$suffix"
${CXX:-g++} -O2 -std=c++17 -shared -fPIC -fvisibility=hidden \
  -I"$pyinc" -I"$pbinc" -I"$omplinc" -I/usr/include/eigen3 \
  "$here/bitrrt.cpp" -o "$out" -lompl
echo "built $out"
