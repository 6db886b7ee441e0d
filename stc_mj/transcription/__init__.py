"""Transcriptions by name. See `base.Transcription` for the contract."""

from .base import Decision, Layout, Points, Transcription
from .hermite_simpson import HermiteSimpson
from .thesis_fd import ThesisFD
from .trapezoidal import Trapezoidal

TRANSCRIPTIONS: dict[str, Transcription] = {
    t.name: t for t in (Trapezoidal(), HermiteSimpson(), ThesisFD())
}


def get_transcription(name: str) -> Transcription:
    """The registered transcription called name; ValueError listing the accepted names."""
    try:
        return TRANSCRIPTIONS[name]
    except KeyError:
        raise ValueError(
            f"unknown transcription '{name}'; accepted: {', '.join(TRANSCRIPTIONS)}"
        ) from None


__all__ = ["TRANSCRIPTIONS", "Decision", "Layout", "Points", "Transcription", "get_transcription"]
