"""The case-based learner's input checks and the fused tick's argument struct.

A mixin of ``navbot.learners.case_based.CaseBasedLearner`` (split out to keep that module
short); it uses the learner's attributes (``_dshape``, ``grid``, ``a_low``, ...).
"""

from __future__ import annotations

import numpy as np

from navbot.learners.case_based_kernels import tick_bundle
from navbot.spaces import check_array

__all__: list[str] = []


class CaseBasedInputs:
    """Input checks (states, actions) and the fused tick's struct, for CaseBasedLearner."""

    def _vec(self, name: str, x) -> np.ndarray:
        # fast path: finiteness is checked inside the kernels; the entry points need
        # writeable C-contiguous float64 arrays
        if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == self._dshape:
            fl = x.flags  # a new flags object per access: read it once
            if fl.c_contiguous and fl.writeable:
                return x
        return np.array(check_array(name, x, self._dshape), dtype=np.float64, order="C")

    def _batch(self, states) -> np.ndarray:
        arr = check_array("states", states)
        if arr.ndim != 2 or arr.shape[1] != self._dshape[0]:
            raise ValueError(f"states must have shape (n, {self._dshape[0]}), got {arr.shape}")
        if not (arr.flags.c_contiguous and arr.flags.writeable):
            arr = np.array(arr, order="C")
        return arr

    def _norm_action(self, action) -> np.ndarray:
        """The normalized kernel coordinates of an action."""
        if self.discrete:
            if type(action) is int and 0 <= action < self.n_actions:
                return self._rows[action]
            return self.grid[self.action_space.check("action", action)]
        a = self.action_space.check("action", action)
        return (a - self.a_low) / self.a_span

    def _to_action(self, idx: int, an: np.ndarray):
        if self.discrete:
            return int(idx)
        return self.a_low + np.clip(an, 0.0, 1.0) * self.a_span

    # -- the fused tick's struct of bundles ------------------------------------------
    def _tick_bundle(self) -> None:
        """(Re)build the fused tick's struct of bundles (``learn_act``)."""
        cb, mem = self.cases, self.memory
        ma = None if mem is None else mem.arrays
        self._tb_key = (cb.arrays, cb.params, self.learn_params, ma)
        pp = None if mem is None else self.plan_params
        self._tb = tick_bundle(cb.arrays, cb.params, self.actions, self.action_params,
                               self.learn_params, ma, pp)  # fmt: skip
