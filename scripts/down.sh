#!/usr/bin/env bash
# Stop what `make up` started: SIGTERM to honcho, which stops every service in turn.
cd "$(dirname "$0")/.."
RUN_DIR=${DEEPBUILDER_RUN_DIR:-.run}
pidfile=$RUN_DIR/up.pid
if [[ ! -f $pidfile ]] || ! kill -0 "$(cat "$pidfile")" 2>/dev/null; then
  echo "down: nothing is running"
  rm -f "$pidfile"
  exit 0
fi
pid=$(cat "$pidfile")
kill -TERM "$pid"
for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
if kill -0 "$pid" 2>/dev/null; then echo "down: honcho ($pid) did not stop in 10 s" >&2; exit 1; fi
rm -f "$pidfile"
echo "down: stopped"
