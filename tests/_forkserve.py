"""A fork server for the kill -9 tests: import once, then fork one ``dronerange serve`` per line.

Started as a subprocess; each line on stdin is a JSON object ``{"args": [...], "log":
PATH}``. The server forks a child that runs the command line's ``main`` with those
arguments (the real ``serve``, in its own process, with its own sockets and database
connections), its output going to ``log``, and answers the child's pid on stdout.
A restart of a killed base then costs the base's start (the log's replay, the socket),
not a fresh interpreter's imports, which on two loaded cores take seconds. Nothing is
shared with the children but the imported code: the fork server opens no connection
and starts no thread. Children are reaped by the kernel (``SIGCHLD`` ignored).
"""

from __future__ import annotations

import json
import os
import signal
import sys


def main() -> None:
    """Read a line, fork a serve, print its pid; until stdin closes."""
    import psycopg  # noqa: F401 - warm the imports every base needs
    import uvicorn  # noqa: F401

    import dronerange.service.app
    import dronerange.service.serving  # noqa: F401
    from dronerange.cli import main as cli_main

    signal.signal(signal.SIGCHLD, signal.SIG_IGN)
    for line in sys.stdin:
        order = json.loads(line)
        pid = os.fork()
        if pid == 0:
            signal.signal(signal.SIGCHLD, signal.SIG_DFL)
            out = os.open(order["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            null = os.open(os.devnull, os.O_RDONLY)
            os.dup2(null, 0)
            os.dup2(out, 1)
            os.dup2(out, 2)
            sys.argv = ["dronerange", *order["args"]]
            code = 1
            try:
                cli_main()
                code = 0
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(code)
        print(pid, flush=True)


if __name__ == "__main__":
    main()
