"""Calling a numba kernel through its compiled entry point (the learners' hot paths)."""

from __future__ import annotations

__all__ = ["EntryPoint"]


class EntryPoint:
    """Call a numba kernel through its compiled entry point once its types are known.

    The dispatcher resolves the type of every argument on every call (about 0.2 us each);
    our kernels are always called with the same types (the bundles, and states validated
    to writeable C-contiguous float64), so after the first call the compiled entry point
    is used directly. Falls back to the dispatcher if numba does not expose it.
    """

    def __init__(self, dispatcher):
        self.dispatcher = dispatcher
        self.entry = None

    def __call__(self, *args):
        if self.entry is not None:
            return self.entry(*args)
        out = self.dispatcher(*args)
        try:
            import numba

            sig = tuple(numba.typeof(a) for a in args)
            self.entry = self.dispatcher.overloads[sig].entry_point
        except Exception:  # internal numba API: keep the (slower) dispatcher
            self.entry = None
        return out
