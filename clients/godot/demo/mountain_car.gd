extends Node
# Mountain-Car in GDScript (the dynamics of navbot/worlds/mountain_car.py): CARS cars learn
# through the NavBot node, one act_batch and one reward_batch per physics tick. Before and
# after FRAMES ticks the greedy policy drives the cars from STARTS fixed uniform starts
# (at most 200 steps each); the scene prints one line "NAVBOT_RESULT {json}" and quits.
# Environment: NAVBOT_PORT, NAVBOT_TOKEN, NAVBOT_SEED, NAVBOT_FRAMES, NAVBOT_CARS,
# NAVBOT_TIMEOUT_MSEC. At the end, one more car checks reward_act (probe_reward_act).
# Run headless without a frame clock: godot3-server --fixed-fps 60 --path clients/godot

const X_MIN = -1.2
const X_MAX = 0.5
const V_MAX = 0.07
const STARTS = 50
const MAX_STEPS = 200
const PROBE = 20

onready var bot = $NavBot
var cars := 16
var frames := 1500
var frame := 0
var rng := RandomNumberGenerator.new()
var states := []
var ages := []
var agents := []
var starts := []
var untrained := 0.0
var sent := 0
var t0 := 0


func _env_int(name: String, default: int) -> int:
	var v = OS.get_environment(name)
	return int(v) if v != "" else default


func _ready():
	t0 = OS.get_ticks_msec()
	bot.port = _env_int("NAVBOT_PORT", bot.port)
	bot.token = OS.get_environment("NAVBOT_TOKEN")
	bot.timeout_msec = _env_int("NAVBOT_TIMEOUT_MSEC", bot.timeout_msec)
	var seed_value = _env_int("NAVBOT_SEED", 0)
	bot.brain_seed = seed_value
	bot.brain_name = "godot-mountain-car-%d-%d" % [seed_value, OS.get_process_id()]
	frames = _env_int("NAVBOT_FRAMES", frames)
	cars = _env_int("NAVBOT_CARS", cars)
	rng.seed = seed_value + 1
	if not bot.start():
		_finish({"error": bot.last_error, "message": bot.last_message}, 2)
		return
	for i in range(STARTS):
		starts.append(_uniform())
	untrained = greedy_steps(starts)
	for i in range(cars):
		agents.append("car%d" % i)
		states.append(_uniform())
		ages.append(0)


func _uniform() -> Array:
	return [rng.randf_range(X_MIN, X_MAX), rng.randf_range(-V_MAX, V_MAX)]


# One step of Mountain-Car: [next state, reached the goal].
static func step(s: Array, action: int) -> Array:
	var v = clamp(s[1] + 0.001 * (action - 1) - 0.0025 * cos(3.0 * s[0]), -V_MAX, V_MAX)
	var x = clamp(s[0] + v, X_MIN, X_MAX)
	if x <= X_MIN:
		v = 0.0
	return [[x, v], x >= X_MAX]


func greedy_steps(from: Array) -> float:
	var S = from.duplicate(true)
	var done = []
	var steps = []
	for i in range(S.size()):
		done.append(false)
		steps.append(0)
	for t in range(MAX_STEPS):
		if not (false in done):
			break
		var A = bot.act_batch(S, null, false)
		if A == null:
			return -1.0
		for i in range(S.size()):
			if done[i]:
				continue
			var r = step(S[i], A[i])
			S[i] = r[0]
			steps[i] += 1
			done[i] = r[1]
	var total = 0
	for n in steps:
		total += n
	return float(total) / steps.size()


func _physics_process(_delta):
	if frame >= frames or states.empty():
		return
	var A = bot.act_batch(states, agents)
	if A == null:
		_finish({"error": bot.last_error, "message": bot.last_message}, 3)
		return
	var next = []
	var term = []
	var trunc = []
	for i in range(cars):
		var r = step(states[i], A[i])
		next.append(r[0])
		term.append(r[1])
		trunc.append(not r[1] and ages[i] + 1 >= MAX_STEPS)
	var rewards = []
	for i in range(cars):
		rewards.append(-1.0)
	if not bot.reward_batch(rewards, agents, term, trunc, next):
		_finish({"error": bot.last_error, "message": bot.last_message}, 3)
		return
	sent += cars
	for i in range(cars):
		if term[i] or trunc[i]:
			states[i] = _uniform()
			ages[i] = 0
		else:
			states[i] = next[i]
			ages[i] += 1
	frame += 1
	if frame == frames:
		var trained = greedy_steps(starts)
		var st = bot.stats()
		var b = st["brain"] if st != null else {}
		var probe = probe_reward_act(b)
		if probe.empty():
			_finish({"error": bot.last_error, "message": bot.last_message}, 3)
			return
		_finish({
			"probe_ticks": probe["ticks"],
			"probe_transitions": probe["transitions"],
			"untrained": untrained,
			"trained": trained,
			"frames": frames,
			"cars": cars,
			"sent": sent,
			"ticks": b.get("ticks", -1),
			"transitions": b.get("transitions", -1),
			"dropped": b.get("dropped", -1),
			"pending": b.get("pending", -1),
			"cases": b.get("cases", -1),
			"msec": OS.get_ticks_msec() - t0,
		}, 0)


# One more car, agent "probe", for PROBE ticks of reward_act (one message a tick) and a
# terminal reward: how many ticks and transitions the brain counted meanwhile.
func probe_reward_act(before: Dictionary) -> Dictionary:
	var s = [-0.5, 0.0]
	var a = bot.reward_act(null, s, "probe")
	for t in range(PROBE):
		if a == null:
			return {}
		var r = step(s, a)
		s = [-0.5, 0.0] if r[1] else r[0]
		a = bot.reward_act(-1.0, s, "probe", r[1])
	if a == null or not bot.reward(-1.0, "probe", true):
		return {}
	var st = bot.stats()
	if st == null:
		return {}
	return {
		"ticks": st["brain"]["ticks"] - before.get("ticks", 0),
		"transitions": st["brain"]["transitions"] - before.get("transitions", 0),
	}


func _finish(result: Dictionary, code: int):
	print("NAVBOT_RESULT " + JSON.print(result))
	bot.close()
	get_tree().quit(code)
