"""Child processes of a command: they die with it, and they see the environment the user gave.

``die_with_parent`` runs in a child between fork and exec (``preexec_fn``): Linux then sends the
child SIGTERM when the process that started it dies, however it dies (SIGKILL included), so no
viewer or helper outlives the command. ``child_env`` is the environment without the defaults this
package sets for itself (rerun's ``RUST_LOG=off``), so a child logs as the user asked.
"""
from __future__ import annotations

import os
import signal

#: Environment variables this process set for itself, not for its children.
OWN_DEFAULTS: set = set()


def set_own_default(name: str, value: str) -> None:
    """``os.environ.setdefault`` for this process only: children do not inherit it (``child_env``)."""
    if name not in os.environ:
        os.environ[name] = value
        OWN_DEFAULTS.add(name)


def child_env() -> dict:
    return {k: v for k, v in os.environ.items() if k not in OWN_DEFAULTS}


def die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
