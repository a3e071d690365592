#!/usr/bin/env bash
# Stop what `make up` started: SIGTERM to its supervisor (scripts/supervise.py), which stops every service
# in turn (the instance manager ends its simulation workers on the way out).
cd "$(dirname "$0")/.."
RUN_DIR=${DEEPBUILDER_RUN_DIR:-.run}
pidfile=$RUN_DIR/up.pid
alive() {  # running, not a zombie waiting for its parent to reap it
  local state
  state=$(ps -o stat= -p "$1" 2>/dev/null)
  [[ -n $state && $state != Z* ]]
}
if [[ ! -f $pidfile ]] || ! alive "$(cat "$pidfile")"; then
  echo "down: nothing is running"
  rm -f "$pidfile"
  exit 0
fi
pid=$(cat "$pidfile")
kill -TERM "$pid"
for _ in $(seq 150); do alive "$pid" || break; sleep 0.1; done
if alive "$pid"; then echo "down: the supervisor ($pid) did not stop in 15 s" >&2; exit 1; fi
rm -f "$pidfile"
echo "down: stopped"
