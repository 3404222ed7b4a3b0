extends Node
# NavBot: a node that connects to `navbot serve`, creates (or joins) a named brain and
# serves act/reward calls from _physics_process. Protocol 1.1: one JSON object per line,
# one reply per request, in order (docs/readme/serve.md). Godot 3.x; see README.md for 4.x.
#
# Calls block until the reply arrives (a loopback round trip is about 0.1 ms), so an
# action is ready in the same physics tick. Errors are returned, never thrown: every call
# sets `last_error` ("" when it succeeded) and returns null on failure.

signal failed(code, message)

const PROTOCOL_VERSION = "1.1"

export var host := "127.0.0.1"
export var port := 7878
export var token := ""
export var brain_name := "bot"
export var observation_low := [-1.0, -1.0]
export var observation_high := [1.0, 1.0]
export var n_actions := 3
export var config := {}
export var brain_seed := 0
export var connect_on_ready := true
export var timeout_msec := 10000

var last_error := ""
var last_message := ""
var hello := {}
var brain := {}
var _tcp := StreamPeerTCP.new()
var _pending := ""


func _ready():
	if connect_on_ready:
		start()


# Connect, say hello and create the brain; true when all three worked.
func start() -> bool:
	if not open():
		return false
	var msg = {
		"op": "create",
		"name": brain_name,
		"observation_space": {"low": observation_low, "high": observation_high},
		"action_space": {"n": n_actions},
		"seed": brain_seed,
	}
	if not config.empty():
		msg["config"] = config
	var reply = request(msg)
	if reply == null:
		return false
	brain = reply
	return true


# Connect and say hello (no brain yet).
func open() -> bool:
	if _tcp.connect_to_host(host, port) != OK:
		return _fail("connect", "cannot connect to %s:%d" % [host, port])
	var t0 = OS.get_ticks_msec()
	while _tcp.get_status() == StreamPeerTCP.STATUS_CONNECTING:
		if OS.get_ticks_msec() - t0 > timeout_msec:
			return _fail("connect", "timed out connecting to %s:%d" % [host, port])
		OS.delay_usec(200)
	if _tcp.get_status() != StreamPeerTCP.STATUS_CONNECTED:
		return _fail("connect", "cannot connect to %s:%d" % [host, port])
	_tcp.set_no_delay(true)
	var msg = {"op": "hello", "v": PROTOCOL_VERSION, "client": "navbot-godot3"}
	if token != "":
		msg["token"] = token
	var reply = request(msg)
	if reply == null:
		return false
	hello = reply
	return true


# The action for one observation (an Array of numbers): an int, or null on error.
# `explore = false` alone is a pure greedy query; `learn` (true/false) overrides that.
func act(obs: Array, agent = 0, explore := true, learn = null):
	var msg = {"op": "act", "obs": obs, "agent": agent}
	if not explore:
		msg["explore"] = false
	if learn != null:
		msg["learn"] = learn
	return _act_reply(msg)


# Report the reward of this agent's last action; true when accepted.
func reward(r: float, agent = 0, terminal := false, truncated := false, final_obs = null) -> bool:
	var msg = {"op": "reward", "r": r, "agent": agent}
	_episode_end(msg, terminal, truncated, final_obs)
	return request(msg) != null


# Report `r` for this agent's last action, then act on `obs`: one message and one reply a
# tick (protocol 1.1). `r` null: act only (the agent's first tick). The action, or null.
func reward_act(r, obs: Array, agent = 0, terminal := false, truncated := false, final_obs = null):
	var msg = {"op": "reward_act", "obs": obs, "agent": agent}
	if r != null:
		msg["r"] = r
	_episode_end(msg, terminal, truncated, final_obs)
	return _act_reply(msg)


# Actions for many bots in one message; `obs` is an Array of observations.
func act_batch(obs: Array, agents = null, explore := true, learn = null):
	var msg = {"op": "act_batch", "obs": obs, "explore": explore}
	if agents != null:
		msg["agents"] = agents
	if learn != null:
		msg["learn"] = learn
	var reply = request(msg)
	if reply == null:
		return null
	var out = []
	for a in reply["actions"]:
		out.append(_action(a))
	return out


# Rewards for many bots; `terminal` / `truncated` are bools or Arrays of bools.
func reward_batch(rewards: Array, agents = null, terminal = false, truncated = false, final_obs = null) -> bool:
	var msg = {"op": "reward_batch", "rewards": rewards, "terminal": terminal, "truncated": truncated}
	if agents != null:
		msg["agents"] = agents
	if final_obs != null:
		msg["final_obs"] = final_obs
	return request(msg) != null


func explain(obs: Array):
	var reply = request({"op": "explain", "obs": obs})
	return null if reply == null else reply["explain"]


func stats():
	return request({"op": "stats"})


func save():
	var reply = request({"op": "save"})
	return null if reply == null else reply["path"]


func close_brain():
	return request({"op": "close"})


func close():
	_tcp.disconnect_from_host()


# Send one request and wait for its reply: a Dictionary, or null (see last_error).
func request(msg: Dictionary):
	if _tcp.get_status() != StreamPeerTCP.STATUS_CONNECTED:
		return _fail("closed", "not connected to navbot serve")
	if _tcp.put_data((to_json_line(msg) + "\n").to_utf8()) != OK:
		return _fail("closed", "cannot send to navbot serve")
	var line = _read_line()
	if line == null:
		return null
	var parsed = JSON.parse(line)
	if parsed.error != OK or typeof(parsed.result) != TYPE_DICTIONARY:
		return _fail("malformed", "reply is not a JSON object: " + line.left(200))
	var reply = parsed.result
	if not reply.get("ok", false):
		return _fail(str(reply.get("error", "?")), str(reply.get("message", "")))
	last_error = ""
	last_message = ""
	return reply


func _read_line():
	var t0 = OS.get_ticks_msec()
	while true:
		var nl = _pending.find("\n")
		if nl >= 0:
			var line = _pending.substr(0, nl)
			_pending = _pending.substr(nl + 1, _pending.length() - nl - 1)
			return line
		var n = _tcp.get_available_bytes()
		if n > 0:
			var got = _tcp.get_partial_data(n)
			if got[0] != OK:
				return _fail("closed", "navbot serve closed the connection")
			_pending += got[1].get_string_from_utf8()
		elif _tcp.get_status() != StreamPeerTCP.STATUS_CONNECTED:
			return _fail("closed", "navbot serve closed the connection")
		elif OS.get_ticks_msec() - t0 > timeout_msec:
			return _fail("timeout", "no reply from navbot serve in %d ms" % timeout_msec)
		else:
			OS.delay_usec(10)
	return null


func _fail(code: String, message: String):
	last_error = code
	last_message = message
	emit_signal("failed", code, message)
	push_warning("NavBot: %s: %s" % [code, message])
	return null


# How an episode ended, as reward and reward_act send it: only the flags that are set.
static func _episode_end(msg: Dictionary, terminal: bool, truncated: bool, final_obs) -> void:
	if terminal:
		msg["terminal"] = true
	if truncated:
		msg["truncated"] = true
	if final_obs != null:
		msg["final_obs"] = final_obs


# The reply's action to an act or reward_act message, or null on error.
func _act_reply(msg: Dictionary):
	var reply = request(msg)
	if reply == null:
		return null
	return _action(reply["action"])


static func _action(a):
	if typeof(a) == TYPE_REAL:
		return int(a)  # JSON numbers arrive as floats; discrete actions are indices
	return a


# JSON with full float precision (Godot 3's JSON.print keeps 6 significant digits).
static func to_json_line(v) -> String:
	match typeof(v):
		TYPE_DICTIONARY:
			var parts = []
			for k in v:
				parts.append(JSON.print(str(k)) + ":" + to_json_line(v[k]))
			return "{" + PoolStringArray(parts).join(",") + "}"
		TYPE_ARRAY, TYPE_REAL_ARRAY, TYPE_INT_ARRAY:
			var parts = []
			for x in v:
				parts.append(to_json_line(x))
			return "[" + PoolStringArray(parts).join(",") + "]"
		TYPE_REAL:
			if is_nan(v) or is_inf(v):
				return "null"  # refused by the server with a clear error
			return "%.12f" % v
		TYPE_INT:
			return str(v)
		TYPE_BOOL:
			return "true" if v else "false"
		TYPE_NIL:
			return "null"
		_:
			return JSON.print(str(v))
