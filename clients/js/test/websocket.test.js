// The JS client's WebSocket transport (the browser's) against `navbot serve --websocket-port`.
// Run: NAVBOT_WS_URL=ws://127.0.0.1:PORT node --experimental-websocket --test test/websocket.test.js
// (Node 22 has WebSocket without the flag). Skipped when NAVBOT_WS_URL is not set.
import { test } from "node:test";
import assert from "node:assert/strict";
import { NavBotClient, NavBotError } from "../navbot.js";

const URL = process.env.NAVBOT_WS_URL;
const skip = !URL
  ? "NAVBOT_WS_URL is not set"
  : typeof globalThis.WebSocket !== "function"
    ? "this Node has no WebSocket (Node 20: --experimental-websocket)"
    : false;
const OBS = { low: [-1.2, -0.07], high: [0.5, 0.07] };

function step([x, v], action) { // navbot's Mountain-Car (navbot/worlds/mountain_car.py)
  let v2 = Math.min(0.07, Math.max(-0.07, v + 0.001 * (action - 1) - 0.0025 * Math.cos(3 * x)));
  const x2 = Math.min(0.5, Math.max(-1.2, x + v2));
  if (x2 <= -1.2) v2 = 0;
  return [[x2, v2], x2 >= 0.5];
}

test("the WebSocket transport carries the protocol: ticks, batches, errors", { skip }, async () => {
  const c = await NavBotClient.connect({ url: URL });
  assert.equal(c.hello.v, "1.1");
  await c.create(`js-ws-${process.pid}`, OBS, { n: 3 }, { seed: 1 });
  await assert.rejects(c.act([0.1]), (e) => e instanceof NavBotError && e.code === "bad_value");
  await assert.rejects(c.request({ op: "fly" }), (e) => e.code === "unknown_op");
  let s = [-0.5, 0.0];
  let sent = 0;
  let terminals = 0;
  let reward = null;
  for (let t = 0; t < 300; t++) { // one car; each reward is in flight with the next act
    const act = c.act(s);
    if (reward) await reward;
    const [s2, term] = step(s, await act);
    const done = term || t === 299;
    reward = c.reward(-1, { terminal: done });
    sent += 1;
    if (done) terminals += 1;
    s = term ? [-0.5, 0.0] : s2;
  }
  await reward;
  let a = await c.rewardAct(null, s, { agent: "one" }); // protocol 1.1: one message a tick
  for (let t = 0; t < 100; t++) {
    const [s2, term] = step(s, a);
    s = term ? [-0.5, 0.0] : s2;
    a = await c.rewardAct(-1, s, { agent: "one", terminal: term });
    sent += 1;
    if (term) terminals += 1;
  }
  await c.reward(-1, { agent: "one", terminal: true });
  sent += 1;
  terminals += 1;
  const cars = Array.from({ length: 8 }, (_, i) => [-1.0 + 0.1 * i, 0.0]);
  const agents = cars.map((_, i) => `car${i}`);
  for (let t = 0; t < 20; t++) {
    const A = await c.actBatch(cars, { agents });
    assert.equal(A.length, cars.length);
    await c.rewardBatch(cars.map(() => -1), { agents, terminal: t === 19 });
    sent += cars.length;
  }
  terminals += cars.length;
  const greedy = await c.actBatch(cars, { explore: false });
  assert.ok(greedy.every((a) => Number.isInteger(a) && a >= 0 && a < 3));
  const st = (await c.stats()).brain;
  assert.equal(st.ticks, sent);
  assert.equal(st.transitions, sent);
  assert.equal(st.terminals, terminals);
  assert.equal(st.pending, 0);
  c.close();
});
