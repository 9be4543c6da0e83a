"""SIGTERM as an interrupt, for the commands that answer what they have read before they stop.

``hns batch`` (service/cli.py) and ``hns stream`` (service/stream_cli.py) both install
:func:`on_sigterm`: a SIGTERM then stops them where a Ctrl-C would (the work read so far is
answered, the outputs closed, the summary printed), and :class:`Terminated` tells the two apart,
for the exit status (143 for SIGTERM, 130 for Ctrl-C). One module for both, so that neither
command's module imports the other's for it.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Terminated", "on_sigterm"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, stopping a command (``hns batch``, ``hns stream``) as Ctrl-C does: exit 143, not 130."""


def on_sigterm(signum: int, frame: Any) -> None:
    """The SIGTERM handler that raises :class:`Terminated`."""
    raise Terminated
