"""Ctrl-C during a solve: whenever it comes, the solve ends in KeyboardInterrupt and nothing else.

`interruptible` holds SIGINT for the whole of solve(): the NLP's build, CasADi's construction of
IPOPT's functions, IPOPT's run and the unpacking. Where the interrupt lands decides how it ends:

- plain Python code (the NLP's build): KeyboardInterrupt at once;
- Python code that CasADi's C++ called while constructing functions (MujocoResidual's
  get_jacobian, get_reverse, sparsity queries): raising there would not reach the caller as a
  KeyboardInterrupt (CasADi turns it into a RuntimeError, a traceback, or swallows it and goes
  on: the solve then ran to the end and wrote its result). So the interrupt is only recorded
  and the solve's token set; the caller raises once CasADi has returned (Interrupts.check);
- during IPOPT's run (`Interrupts.ipopt`): KeyboardInterrupt at once even inside a callback,
  which CasADi turns into its own interrupt exception: IPOPT stops at that evaluation. Between
  evaluations CasADi polls for signals itself, and the same happens.

Once interrupted, what the abandoned solve still writes to stderr (CasADi's warnings about the
evaluations it cut short) is dropped, so an interrupted command says one line, its own.
A SIGTERM handled by Python is held alike, and once the solve has unwound it is handed to that
handler (the command line's turns it into an interrupt; a pool worker's ends the task). Where
SIGINT is ignored (a sweep's pool workers: Ctrl-C is their parent's) only SIGTERM is held. Off
the main thread nothing is installed: only the solve's token (set by the caller) stops it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType

_CASADI_WRAPPER = os.path.join("casadi", "casadi.py")
_active: Interrupts | None = None  # the solve holding SIGINT on the main thread, if any


def _inside_casadi(frame: FrameType | None) -> bool:
    """Whether the interrupted Python code runs beneath a call into CasADi (a callback or a
    helper that CasADi's C++ called). The frame itself may be CasADi's Python wrapper: raising
    there, before or after its C++ call, is as safe as anywhere."""
    frame = frame.f_back if frame is not None else None
    while frame is not None:
        if frame.f_code.co_filename.endswith(_CASADI_WRAPPER):
            return True
        frame = frame.f_back
    return False


class _Muted:
    """A stand-in for sys.stderr that drops what is written (see the module docstring)."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        """Drop the text."""
        return len(text)

    def flush(self) -> None:
        """Nothing to flush."""

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


class Interrupts:
    """What interruptible() records for one solve: the SIGINTs received and the solve's token."""

    def __init__(self, stop: threading.Event):
        self.stop = stop
        self.count = 0
        self.terminated = False  # one of the signals was SIGTERM
        self.raise_in_callbacks = False  # True during IPOPT's run (see ipopt())
        self._stderr = None

    @property
    def interrupted(self) -> bool:
        """A SIGINT came, or the token was set (by another thread, say)."""
        return self.count > 0 or self.stop.is_set()

    def check(self) -> None:
        """Raise KeyboardInterrupt if interrupted: no partial result may pass for an answer."""
        if self.interrupted:
            raise KeyboardInterrupt("solve interrupted")

    @contextlib.contextmanager
    def ipopt(self) -> Iterator[None]:
        """During IPOPT's run a SIGINT raises even inside CasADi's callbacks."""
        self.raise_in_callbacks = True
        try:
            yield
        finally:
            self.raise_in_callbacks = False

    def _handler(self, signum, frame) -> None:
        self.count += 1
        self.terminated |= signum == signal.SIGTERM
        self.stop.set()  # MuJoCo callbacks return NaN from now on
        if self._stderr is None:
            self._stderr = sys.stderr
            sys.stderr = _Muted(self._stderr)
        if self.raise_in_callbacks or not _inside_casadi(frame):
            raise KeyboardInterrupt

    def _restore(self) -> None:
        if self._stderr is not None:
            sys.stderr = self._stderr
            self._stderr = None


@contextlib.contextmanager
def interruptible(stop: threading.Event) -> Iterator[Interrupts]:
    """Hold SIGINT for a solve (see the module docstring); raises KeyboardInterrupt on leaving
    when interrupted. Nested (run_ipopt inside solve), the outer hold is shared."""
    global _active
    if threading.current_thread() is not threading.main_thread():
        yield Interrupts(stop)
        return
    if _active is not None:
        yield _active
        return
    # SIGINT unless the process ignores Ctrl-C; a SIGTERM with a Python handler (the command
    # line's, a pool worker's) too: raised at once inside a CasADi callback it became a
    # RuntimeError and a traceback (measured: 1 of 50 random kills of `stc-mj solve`, and a
    # sweep worker stopped by Ctrl-C). SIG_DFL and SIG_IGN stay as they are.
    held = {
        sig: handler
        for sig in (signal.SIGINT, signal.SIGTERM)
        if callable(handler := signal.getsignal(sig))
    }
    if not held:
        yield Interrupts(stop)
        return
    state = _active = Interrupts(stop)
    for sig in held:
        signal.signal(sig, state._handler)
    try:
        yield state
    except Exception:
        # CasADi may turn an interrupt into its own error (a RuntimeError naming
        # KeyboardInterrupt): after a signal, any error is the interrupt's.
        if not state.count:
            raise
    except KeyboardInterrupt:
        if not state.count:
            raise
    finally:
        for sig, handler in held.items():
            signal.signal(sig, handler)
        state._restore()
        _active = None
    if state.terminated and signal.SIGTERM in held:
        held[signal.SIGTERM](signal.SIGTERM, None)  # the program's own answer to SIGTERM
    state.check()
