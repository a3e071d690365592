#!/usr/bin/env bash
# Stop what `make up` started: SIGTERM to honcho, which stops every service; the instance
# manager stops its simulation workers on the way out.
cd "$(dirname "$0")/.."
if [[ ! -f .run/up.pid ]]; then echo "down: nothing is running (no .run/up.pid)"; exit 0; fi
pid=$(cat .run/up.pid)
honcho_pid=$(pgrep -P "$pid" -f honcho || true)
kill -TERM ${honcho_pid:-$pid} 2>/dev/null || true
for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
echo "down: stopped"
