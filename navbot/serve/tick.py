"""The tick ops of ``navbot serve``: act, reward, reward_act, act_batch, reward_batch.

``TickOps`` is the part of ``Server`` that handles them (a mixin: it uses the server's
config and brain lookup). A refused request changes no brain: every field is checked,
and every value NavBrain could refuse is checked, before the brain is called.
"""

from __future__ import annotations

import numpy as np

import navbot.serve.protocol as P
from navbot.serve.protocol import ProtocolError

__all__ = ["TickOps"]

_OK_LINE = b'{"ok":true}\n'
_ACT = frozenset({"op", "id", "brain", "obs", "agent", "explore", "learn"})
_REWARD = frozenset({"op", "id", "brain", "r", "agent", "terminal", "truncated", "final_obs"})
_TICK_ONLY = frozenset({"terminal", "truncated", "final_obs"})
_REWARD_ACT = _ACT | _REWARD
_ACT_BATCH = frozenset({"op", "id", "brain", "obs", "agents", "explore", "learn"})
_REWARD_BATCH = frozenset(
    {"op", "id", "brain", "rewards", "agents", "terminal", "truncated", "final_obs"}
)


def _brain_id(cid: int, agent):
    """Connection ``cid``'s agent as the brain sees it: ``cid * 2**32 + agent`` for an int in
    [0, 2**32) (NavBrain's fast path: no id check), else ``"cid/iAGENT"`` / ``"cid/sAGENT"``."""
    if agent.__class__ is int:
        if 0 <= agent < _SPAN and cid < _MAX_CID:
            return (cid << 32) | agent
        return f"{cid}/i{agent}"
    return f"{cid}/s{agent}"


_SPAN = 1 << 32
_MAX_CID = 1 << 30  # (cid << 32) | agent stays below 2**62


class TickOps:
    """act, reward, reward_act, act_batch and reward_batch of ``Server``."""

    def _key(self, conn, hosted, agent, learn: bool):
        """The namespaced brain agent id; refuses a new agent beyond max_agents."""
        key = _brain_id(conn.cid, agent)
        if learn and len(conn.keys[hosted.name]) >= self.config.max_agents:
            if key not in conn.keys[hosted.name]:
                raise ProtocolError(
                    "limit", f"more than {self.config.max_agents} agents on one connection"
                )
        return key

    # -- ops ----------------------------------------------------------------------------

    def _tick_target(self, conn, msg: dict, fields, op: str, required: str):
        """The brain an act/reward message is for, after its fields are checked (the
        connection's current brain unless the message names one)."""
        if not fields.issuperset(msg):
            P.check_fields(msg, fields)
        hosted = self._hosted(conn, msg) if "brain" in msg else conn.current
        if hosted is None:
            hosted = self._hosted(conn, msg)
        if required not in msg:
            raise ProtocolError("bad_request", f"{op}: missing field {required!r}")
        return hosted

    def _act(self, conn, msg: dict) -> dict | bytes:
        hosted = self._tick_target(conn, msg, _ACT, "act", "obs")
        obs = P.vector(msg["obs"], "obs")
        return self._act_with(conn, hosted, msg, obs, *self._act_args(conn, hosted, msg))

    def _reward(self, conn, msg: dict) -> dict | bytes:
        hosted = self._tick_target(conn, msg, _REWARD, "reward", "r")
        self._reward_with(hosted, "reward", *self._reward_args(conn, hosted, msg))
        return {"ok": True} if "id" in msg else _OK_LINE

    def _reward_act(self, conn, msg: dict) -> dict | bytes:
        """reward (when ``r`` is given) and then act, for the same agent: one message and
        one reply a tick. Everything is checked before the reward is given, so a refused
        request changes nothing."""
        hosted = self._tick_target(conn, msg, _REWARD_ACT, "reward_act", "obs")
        obs = P.vector(msg["obs"], "obs")
        act_args = self._act_args(conn, hosted, msg)
        if "r" in msg:
            reward_args = self._reward_args(conn, hosted, msg)
            _acceptable(hosted.brain, obs)  # act cannot refuse obs once the reward is in
            self._reward_with(hosted, "reward_act", *reward_args)
        elif not _TICK_ONLY.isdisjoint(msg):
            raise ProtocolError("bad_request", "reward_act: terminal/truncated/final_obs need r")
        return self._act_with(conn, hosted, msg, obs, *act_args)

    def _act_args(self, conn, hosted, msg: dict) -> tuple:
        explore = msg.get("explore", True)
        if explore is not True:
            explore = P.flag(explore, "explore")
        learn = msg.get("learn")
        if learn is not None:
            learn = P.flag(learn, "learn")
        learning = explore if learn is None else learn
        key = self._key(conn, hosted, P.agent(msg.get("agent", 0)), learning)
        return explore, learn, learning, key

    def _act_with(self, conn, hosted, msg, obs, explore, learn, learning, key) -> dict | bytes:
        try:
            a = hosted.brain.act(obs, explore=explore, agent_id=key, learn=learn)
        except ValueError as exc:
            raise ProtocolError("bad_value", f"{msg['op']}: {exc}") from None
        if learning:
            conn.keys[hosted.name].add(key)
            hosted.dirty = True
        if a.__class__ is int and "id" not in msg:  # the common reply, encoded by hand
            return b'{"ok":true,"action":%d}\n' % a
        return {"ok": True, "action": a if a.__class__ is int else np.asarray(a).tolist()}

    def _reward_args(self, conn, hosted, msg: dict) -> tuple:
        r = P.number(msg["r"], "r")
        terminal = P.flag(msg.get("terminal", False), "terminal")
        truncated = P.flag(msg.get("truncated", False), "truncated")
        final = msg.get("final_obs")
        if final is not None:
            final = P.vector(final, "final_obs")
        key = self._key(conn, hosted, P.agent(msg.get("agent", 0)), False)
        return float(r), terminal, truncated, key, final

    @staticmethod
    def _reward_with(hosted, op: str, r, terminal, truncated, key, final) -> None:
        try:
            hosted.brain.reward(
                r, terminal=terminal, truncated=truncated, agent_id=key, final_obs=final
            )
        except ValueError as exc:
            raise ProtocolError("bad_value", f"{op}: {exc}") from None
        hosted.dirty = True

    def _act_batch(self, conn, msg: dict) -> dict:
        P.check_fields(msg, _ACT_BATCH, ("obs",))
        hosted = self._hosted(conn, msg)
        obs = P.matrix(msg["obs"], "obs")
        n = len(obs)
        explore = P.flag(msg.get("explore", True), "explore")
        learn = msg.get("learn")
        if learn is not None:
            learn = P.flag(learn, "learn")
        learning = explore if learn is None else learn
        ids = P.agents(msg["agents"], n) if "agents" in msg else list(range(n))
        keys = self._keys(conn, hosted, ids, learning)
        try:
            A = hosted.brain.act_batch(obs, agent_ids=keys, explore=explore, learn=learn)
        except ValueError as exc:
            raise ProtocolError("bad_value", f"act_batch: {exc}") from None
        if learning:
            self._record(conn, hosted, keys)
            hosted.dirty = True
        return {"ok": True, "actions": A.tolist()}

    def _keys(self, conn, hosted, ids: list, learn: bool) -> list:
        cid = conn.cid
        keys = [_brain_id(cid, a) for a in ids]
        if learn:
            known = conn.keys[hosted.name]
            new = sum(1 for k in keys if k not in known)
            if new and len(known) + new > self.config.max_agents:
                raise ProtocolError(
                    "limit", f"more than {self.config.max_agents} agents on one connection"
                )
        return keys

    def _record(self, conn, hosted, keys: list) -> None:
        conn.keys[hosted.name].update(keys)

    def _reward_batch(self, conn, msg: dict) -> dict:
        P.check_fields(msg, _REWARD_BATCH, ("rewards",))
        hosted = self._hosted(conn, msg)
        rewards = P.vector(msg["rewards"], "rewards")
        n = len(rewards)
        terminal = P.flags(msg.get("terminal", False), n, "terminal")
        truncated = P.flags(msg.get("truncated", False), n, "truncated")
        final = msg.get("final_obs")
        if final is not None:
            final = P.matrix(final, "final_obs")
        ids = P.agents(msg["agents"], n) if "agents" in msg else list(range(n))
        keys = self._keys(conn, hosted, ids, False)
        try:
            hosted.brain.reward_batch(
                rewards, terminal=terminal, truncated=truncated, agent_ids=keys, final_obs=final
            )
        except ValueError as exc:
            raise ProtocolError("bad_value", f"reward_batch: {exc}") from None
        hosted.dirty = True
        return {"ok": True}


def _acceptable(brain, obs: np.ndarray) -> None:
    """Refuse what NavBrain.act would refuse in ``obs``: another length, or a point outside
    the box when the brain's out_of_box is 'raise'."""
    space = brain.observation_space
    if obs.shape != space.low.shape:
        raise ProtocolError(
            "bad_value", f"reward_act: obs must hold {space.low.size} numbers, got {obs.size}"
        )
    if brain.config.out_of_box == "raise" and not (
        (obs >= space.low).all() and (obs <= space.high).all()
    ):
        raise ProtocolError("bad_value", "reward_act: obs is outside the box (out_of_box='raise')")
