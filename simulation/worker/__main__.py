"""Entry point of a simulation worker: ``python -m simulation.worker`` (started by the manager).

The socket's fd comes in ``DEEPBUILDER_WORKER_FD``; stdout is not used for the protocol.
"""

from __future__ import annotations

import logging
import os
import socket
import sys

from services.logging import configure_logging
from services.process import FD_ENV, PARENT_ENV, set_parent_death_signal
from services.protocol import BlockingChannel
from simulation.worker.runtime import WorkerRuntime


def main() -> int:
    set_parent_death_signal()
    parent = os.environ.get(PARENT_ENV)
    if parent is not None and parent.isdigit() and os.getppid() != int(parent):
        return 1  # the manager died before the death signal was set
    fd_text = os.environ.get(FD_ENV)
    if fd_text is None:
        sys.stderr.write(f"expected the socket fd in {FD_ENV}; this module is started by the instance manager\n")
        return 2
    configure_logging(os.environ.get("DEEPBUILDER_LOG_LEVEL", "INFO"))
    sock = socket.socket(fileno=int(fd_text))
    try:
        WorkerRuntime(BlockingChannel(sock)).serve()
    except (BrokenPipeError, ConnectionResetError):
        pass
    except Exception:
        logging.getLogger(__name__).exception("worker ended by an error")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
