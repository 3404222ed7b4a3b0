// The JS client drives Mountain-Car cars through navbot serve; the greedy policy must improve.
// Run: node --test clients/js/test/   (starts `python3 -m navbot serve --port 0` itself unless
// NAVBOT_PORT names a running server; NAVBOT_PYTHON picks the interpreter).
import { test, after } from "node:test";
import assert from "node:assert/strict";
import { spawn } from "node:child_process";
import { NavBotClient, NavBotError } from "../navbot.js";

const SEED = Number(process.env.NAVBOT_SEED ?? 0);
const FRAMES = Number(process.env.NAVBOT_FRAMES ?? 1500); // batch ticks of CARS cars each
const CARS = 16;
const STARTS = 50; // greedy evaluation from fixed uniform starts, at most 200 steps each
// Margin set from measurement (3 seeds, 1500 frames of 16 cars, default "planning" preset):
// untrained 196.3 / 176.8 / 180.7 greedy mean steps, trained 53.1 / 55.3 / 49.0, so at
// least 121.5 fewer. Asserted: 60 fewer, about half the smallest gain seen.
const MARGIN = 60;
const OBS = { low: [-1.2, -0.07], high: [0.5, 0.07] };

function rng(seed) { // mulberry32: a small deterministic PRNG
  let a = (seed + 0x6d2b79f5) >>> 0;
  return () => {
    a = (a + 0x6d2b79f5) >>> 0;
    let t = a;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
}

function step([x, v], action) { // navbot's Mountain-Car (navbot/worlds/mountain_car.py)
  let v2 = Math.min(0.07, Math.max(-0.07, v + 0.001 * (action - 1) - 0.0025 * Math.cos(3 * x)));
  const x2 = Math.min(0.5, Math.max(-1.2, x + v2));
  if (x2 <= -1.2) v2 = 0;
  return [[x2, v2], x2 >= 0.5];
}

const uniform = (r) => [-1.2 + 1.7 * r(), -0.07 + 0.14 * r()];

async function greedySteps(client, starts) {
  let S = starts.map((s) => s.slice());
  const steps = new Array(S.length).fill(0);
  const done = new Array(S.length).fill(false);
  for (let t = 0; t < 200 && done.includes(false); t++) {
    const A = await client.actBatch(S, { explore: false });
    S = S.map((s, i) => {
      if (done[i]) return s;
      const [s2, term] = step(s, A[i]);
      steps[i] += 1;
      if (term) done[i] = true;
      return s2;
    });
  }
  return steps.reduce((a, b) => a + b, 0) / steps.length;
}

let server = null;
let port = null;
function serverPort() { // one server for the whole file
  if (port === null) port = startServer();
  return port;
}
async function startServer() {
  if (process.env.NAVBOT_PORT) return Number(process.env.NAVBOT_PORT);
  const python = process.env.NAVBOT_PYTHON ?? "python3";
  server = spawn(python, ["-m", "navbot", "serve", "--port", "0"], { stdio: ["ignore", "pipe", "inherit"] });
  return await new Promise((resolve, reject) => {
    let out = "";
    server.stdout.on("data", (d) => {
      out += d;
      const m = out.match(/listening on [^\s]+:(\d+)/);
      if (m) resolve(Number(m[1]));
    });
    server.on("exit", (code) => reject(new Error(`navbot serve exited with ${code}: ${out}`)));
  });
}
after(() => { if (server) server.kill("SIGTERM"); });

test("errors are replies and the connection stays usable", async () => {
  const c = await NavBotClient.connect({ port: await serverPort() });
  await c.create(`js-errors-${process.pid}`, OBS, { n: 3 });
  await assert.rejects(c.act([0.1]), (e) => e instanceof NavBotError && e.code === "bad_value");
  await assert.rejects(c.act(["x", 1]), (e) => e.code === "bad_request");
  await assert.rejects(c.reward(-1, { agent: "nobody" }), (e) => e.code === "bad_value");
  await assert.rejects(c.request({ op: "fly" }), (e) => e.code === "unknown_op");
  const a = await c.act([-0.5, 0.0]);
  assert.ok(Number.isInteger(a) && a >= 0 && a < 3);
  const st = (await c.stats()).brain;
  assert.equal(st.ticks, 1);
  assert.equal(st.pending, 1);
  c.close();
});

test("cars learn Mountain-Car through the JS client", async () => {
  const c = await NavBotClient.connect({ port: await serverPort() });
  await c.create(`js-mc-${SEED}-${process.pid}`, OBS, { n: 3 }, { seed: SEED });
  const r = rng(SEED);
  const starts = Array.from({ length: STARTS }, () => uniform(r));
  const untrained = await greedySteps(c, starts);
  const agents = Array.from({ length: CARS }, (_, i) => `car${i}`);
  let S = agents.map(() => uniform(r));
  const age = new Array(CARS).fill(0);
  let sent = 0;
  for (let f = 0; f < FRAMES; f++) {
    const A = await c.actBatch(S, { agents });
    const next = S.map((s, i) => step(s, A[i]));
    const term = next.map(([, t]) => t);
    const trunc = next.map(([, t], i) => !t && age[i] + 1 >= 200);
    await c.rewardBatch(new Array(CARS).fill(-1), {
      agents, terminal: term, truncated: trunc, finalObs: next.map(([s2]) => s2),
    });
    sent += CARS;
    S = next.map(([s2, t], i) => {
      if (t || trunc[i]) { age[i] = 0; return uniform(r); }
      age[i] += 1;
      return s2;
    });
  }
  const trained = await greedySteps(c, starts);
  const st = (await c.stats()).brain;
  console.log(`navbot-js: seed ${SEED}, ${FRAMES} frames x ${CARS} cars: greedy mean steps ` +
    `untrained ${untrained.toFixed(1)}, trained ${trained.toFixed(1)} (${st.cases} cases)`);
  assert.equal(st.ticks, sent);
  assert.equal(st.transitions + st.dropped + st.pending, sent);
  assert.ok(trained <= untrained - MARGIN,
    `greedy mean steps ${trained.toFixed(1)} is not ${MARGIN} below untrained ${untrained.toFixed(1)}`);
  c.close();
});
