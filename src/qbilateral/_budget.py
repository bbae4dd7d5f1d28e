"""A wall-clock budget for exact algebra that user input sizes.

The static limits (Q degrees and coefficient sizes in :mod:`qbilateral.design._exprparse`,
``q_order`` per formulation in :class:`~qbilateral.design.DesignParameters`) are checked
before any algebra starts.  They bound the work but not tightly: the cost of exact
rational algebra depends on how the coefficients of a user's Q happen to combine (random
10-digit coefficients in a 4th-order 2x2 Q take half a minute where the paper's filters
take a tenth of a second).  This budget is the last guard: the command line runs every
exact design inside :func:`work_budget`, and work still running when it expires is
stopped with a :class:`~qbilateral._errors.ParameterError` (exit status 2) instead of
running for hours.

The budget is ``QBILATERAL_WORK_BUDGET_S`` seconds (default :data:`DEFAULT_SECONDS`;
``0`` disables it).  It uses ``SIGALRM`` and so acts only in the main thread of a POSIX
process; elsewhere it is a no-op (library callers in threads set their own limits).

A Python signal handler runs only between bytecodes, so the alarm cannot stop one long
call into compiled code (the exact layer's python-flint operations: a single product or
gcd of a large user Q can run for tens of seconds; measured, a 10 s budget ended after
30 s).  So the command line also arms a hard deadline (``exit_prog``): a timer thread that,
:data:`HARD_GRACE_S` after the budget, prints the same one-line error and ends the process
with exit status 2 (``os._exit``: no output has been written yet at that point, as every
command writes its files atomically after the design; an output set's staging directory
already made is removed first).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

from ._errors import ParameterError

__all__ = ["work_budget", "budget_seconds", "DEFAULT_SECONDS", "ENV"]

#: Default budget [s] of one exact design on the command line.
DEFAULT_SECONDS = 60.0
#: Environment variable that sets the budget [s].
ENV = "QBILATERAL_WORK_BUDGET_S"
#: Seconds after the budget at which the hard deadline ends the process (``exit_prog``).
HARD_GRACE_S = 0.5


def budget_seconds() -> float:
    """The budget [s] from ``QBILATERAL_WORK_BUDGET_S`` (default 60; 0 = none)."""
    text = os.environ.get(ENV)
    if text is None or text == "":
        return DEFAULT_SECONDS
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(ENV, text, "a number of seconds in [0, 86400]") from None
    if not 0 <= value <= 86400:
        raise ParameterError(ENV, text, "a number of seconds in [0, 86400]")
    return value


class _Expired(BaseException):
    """Raised inside the work by the alarm; a BaseException so that no ``except
    Exception`` in library code swallows it."""


def _expired_error(what: str, value: object, limit: float) -> ParameterError:
    return ParameterError(
        what, value, f"a design whose exact algebra finishes within the work budget of {limit:g} s "
        f"(set {ENV} to change it; lower the order or simplify the coefficients)"
    )


def _hard_stop(line: str) -> None:
    """The hard deadline (a timer thread): the open output sets' staging directories
    removed, the error line, then exit status 2 at once."""
    try:
        from ._io import remove_live_stages

        remove_live_stages()
        sys.stderr.write(line + "\n")
        sys.stderr.flush()
    finally:
        os._exit(2)


@contextlib.contextmanager
def work_budget(what: str, value: object, seconds: float | None = None, exit_prog: str | None = None):
    """Run the body within ``seconds`` (default :func:`budget_seconds`) of wall-clock time.

    Parameters
    ----------
    what, value : str, object
        The parameter the error names and its value (``"q-file"``, the path).
    seconds : float, optional
        The budget; ``0`` or ``None`` with the variable at 0 disables it.
    exit_prog : str, optional
        The command line's program name (``"qbilateral design"``).  When given, a body still
        inside one compiled call :data:`HARD_GRACE_S` after the budget (where the alarm
        cannot reach it) ends the process: ``"<exit_prog>: error: <the same message>"`` on
        stderr and exit status 2.  Only for a process that has written nothing yet.

    Raises
    ------
    ParameterError
        When the body is still running at the deadline.
    """
    limit = budget_seconds() if seconds is None else float(seconds)
    usable = (
        limit > 0 and hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return

    def expire(signum, frame):
        raise _Expired()

    hard = None
    if exit_prog is not None:
        line = f"{exit_prog}: error: {_expired_error(what, value, limit)}"
        hard = threading.Timer(limit + HARD_GRACE_S, _hard_stop, args=(line,))
        hard.daemon = True
    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, limit)
    if hard is not None:
        hard.start()
    try:
        yield
    except _Expired:
        raise _expired_error(what, value, limit) from None
    finally:
        if hard is not None:
            hard.cancel()
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
