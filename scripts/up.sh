#!/usr/bin/env bash
# Start every service natively on its embedded defaults under honcho (a Procfile runner).
# Ctrl-C, or `make down` from another shell, stops them all; honcho signals each process group.
set -euo pipefail
VENV=${1:-.venv}
cd "$(dirname "$0")/.."
mkdir -p .run
host=${DEEPBUILDER_HOST:-127.0.0.1}
echo "deepbuilder is starting. OpenAPI UIs:"
echo "  instance manager  http://$host:${DEEPBUILDER_MANAGER_PORT:-8000}/docs"
echo "  geometry service  http://$host:${DEEPBUILDER_GEOMETRY_PORT:-8001}/docs"
echo "  fieldbus gateway  http://$host:${DEEPBUILDER_GATEWAY_PORT:-8528}/docs  (monitor page: /)"
echo "Stop with Ctrl-C or 'make down'."
export PATH="$PWD/$VENV/bin:$PATH" PYTHONUNBUFFERED=1
echo $$ > .run/up.pid
trap 'rm -f .run/up.pid' EXIT
"$VENV/bin/honcho" start -f Procfile
