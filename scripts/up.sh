#!/usr/bin/env bash
# Start every service natively on its embedded defaults under scripts/supervise.py (a Procfile runner that
# restarts a service that ends -- crash, kill -9 -- with back-off, as compose's `restart: unless-stopped`).
# Ctrl-C, or `make down` from another shell, stops them all: the supervisor signals each process, and the
# instance manager stops its simulation workers on the way out.
set -euo pipefail
VENV=${1:-.venv}
cd "$(dirname "$0")/.."
RUN_DIR=${DEEPBUILDER_RUN_DIR:-.run}
mkdir -p "$RUN_DIR"
if [[ -f $RUN_DIR/up.pid ]] && kill -0 "$(cat "$RUN_DIR/up.pid")" 2>/dev/null; then
  echo "up: already running (pid $(cat "$RUN_DIR/up.pid")); 'make down' first" >&2
  exit 1
fi
host=${DEEPBUILDER_HOST:-127.0.0.1}
echo "deepbuilder is starting. OpenAPI UIs:"
echo "  instance manager  http://$host:${DEEPBUILDER_MANAGER_PORT:-8000}/docs"
echo "  geometry service  http://$host:${DEEPBUILDER_GEOMETRY_PORT:-8001}/docs"
echo "  fieldbus gateway  http://$host:${DEEPBUILDER_GATEWAY_PORT:-8528}/docs  (monitor page: http://$host:${DEEPBUILDER_GATEWAY_PORT:-8528}/)"
echo "Stop with Ctrl-C or 'make down'. A service that ends is restarted with back-off (see the 'supervise' lines)."
VENV=$(cd "$VENV" && pwd)
export PATH="$VENV/bin:$PATH" PYTHONUNBUFFERED=1
echo $$ > "$RUN_DIR/up.pid"
exec "$VENV/bin/python" scripts/supervise.py Procfile
