"""A stop signal ends a session with the clean-stop sentence, even when it lands inside a C call
that hands it back wrapped in another exception."""

from __future__ import annotations

import ctypes
import os
import signal

import pytest

from study.errors import Stopped
from study.session.folder import clean_stop
from study.session.protocol.load import load_protocol

SMOKE = os.path.join(os.path.dirname(__file__), "..", "protocols", "smoke.toml")


class SignalledArgument:
    """A ctypes argument whose conversion receives `sig`: the handler's exception is raised inside
    ctypes, which re-raises it as `ctypes.ArgumentError` (as EGL's make_current did)."""

    def __init__(self, sig: int) -> None:
        self.sig = sig

    @classmethod
    def from_param(cls, obj: SignalledArgument) -> int:
        os.kill(os.getpid(), obj.sig)  # the handler runs as this call returns, inside ctypes' conversion
        return 0


@pytest.fixture
def libc_abs():
    f = ctypes.CDLL(None).abs
    f.argtypes, f.restype = [SignalledArgument], ctypes.c_int
    return f


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_wrapped_by_ctypes_is_the_clean_stop(tmp_path, libc_abs, sig):
    protocol = load_protocol(SMOKE)
    before = signal.getsignal(sig)
    with pytest.raises(Stopped) as stop:
        with clean_stop(protocol, tmp_path / "out"):
            libc_abs(SignalledArgument(sig))
    assert stop.value.signum == sig and "before the session started" in str(stop.value)
    assert signal.getsignal(sig) is before  # the handlers are given back


def test_without_a_signal_an_error_stays_an_error(tmp_path):
    protocol = load_protocol(SMOKE)
    with pytest.raises(ctypes.ArgumentError):
        with clean_stop(protocol, tmp_path / "out"):
            raise ctypes.ArgumentError("argument 1: a real bug")
