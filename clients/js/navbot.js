// navbot serve client for JavaScript: Node (TCP) and the browser (WebSocket transport).
// One JSON object per line; every request gets one reply, in order. See docs/readme/serve.md.
/// <reference path="./navbot.d.ts" />

export const PROTOCOL_VERSION = "1.1";

/** An error reply from the server; `code` is one of the protocol's error codes. */
export class NavBotError extends Error {
  /** @param {string} code @param {string} message */
  constructor(code, message) {
    super(`${code}: ${message}`);
    this.name = "NavBotError";
    this.code = code;
  }
}

/**
 * A Node TCP transport: JSON lines over a net.Socket (TCP_NODELAY on).
 * @param {string} host @param {number} port
 * @returns {Promise<import("./navbot.d.ts").Transport>}
 */
export async function tcpTransport(host, port) {
  const net = await import("node:net");
  const sock = net.createConnection({ host, port, noDelay: true });
  await new Promise((resolve, reject) => {
    sock.once("connect", resolve);
    sock.once("error", reject);
  });
  let onLine = () => {};
  let onClose = () => {};
  let buf = "";
  sock.setEncoding("utf8");
  sock.on("data", (chunk) => {
    buf += chunk;
    let nl;
    while ((nl = buf.indexOf("\n")) >= 0) {
      const line = buf.slice(0, nl);
      buf = buf.slice(nl + 1);
      onLine(line);
    }
  });
  sock.on("close", () => onClose(new Error("navbot serve closed the connection")));
  sock.on("error", (err) => onClose(err));
  return {
    send: (text) => sock.write(text),
    close: () => sock.end(),
    set onLine(fn) { onLine = fn; },
    set onClose(fn) { onClose = fn; },
  };
}

/**
 * A browser transport: one JSON message per WebSocket text message
 * (`navbot serve --websocket-port`).
 * @param {string} url
 * @returns {Promise<import("./navbot.d.ts").Transport>}
 */
export async function webSocketTransport(url) {
  const ws = new globalThis.WebSocket(url);
  await new Promise((resolve, reject) => {
    ws.onopen = resolve;
    ws.onerror = () => reject(new Error(`cannot open ${url}`));
  });
  const t = {
    send: (text) => ws.send(text.replace(/\n$/, "")),
    close: () => ws.close(),
    set onLine(fn) { ws.onmessage = (ev) => fn(String(ev.data)); },
    set onClose(fn) { ws.onclose = () => fn(new Error("navbot serve closed the connection")); },
  };
  return t;
}

/** A client of navbot serve. Build it with `NavBotClient.connect(...)`. */
export class NavBotClient {
  /** @param {import("./navbot.d.ts").Transport} transport */
  constructor(transport) {
    this.transport = transport;
    /** @type {{resolve: Function, reject: Function}[]} */
    this.waiting = [];
    this.closed = null;
    transport.onLine = (line) => {
      const w = this.waiting.shift();
      if (!w) return;
      let reply;
      try {
        reply = JSON.parse(line);
      } catch (err) {
        w.reject(new NavBotError("malformed", `reply is not JSON: ${line.slice(0, 200)}`));
        return;
      }
      if (reply.ok) w.resolve(reply);
      else w.reject(new NavBotError(reply.error ?? "?", reply.message ?? ""));
    };
    transport.onClose = (err) => {
      this.closed = err;
      for (const w of this.waiting.splice(0)) w.reject(err);
    };
  }

  /**
   * Connect (TCP in Node, or WebSocket when `url` is given) and say hello.
   * @param {import("./navbot.d.ts").ConnectOptions} [options]
   */
  static async connect(options = {}) {
    const { host = "127.0.0.1", port = 7878, token, url, version = PROTOCOL_VERSION } = options;
    const transport = url ? await webSocketTransport(url) : await tcpTransport(host, port);
    const client = new NavBotClient(transport);
    const hello = { op: "hello", v: version, client: "navbot.js" };
    if (token !== undefined) hello.token = token;
    client.hello = await client.request(hello);
    return client;
  }

  /** Send one request; resolves with its reply, rejects with a NavBotError. */
  request(msg) {
    if (this.closed) return Promise.reject(this.closed);
    return new Promise((resolve, reject) => {
      this.waiting.push({ resolve, reject });
      this.transport.send(JSON.stringify(msg) + "\n");
    });
  }

  /** Create (or join, or restart from its save) the named brain; later ops use it. */
  create(name, observationSpace, actionSpace, { config, seed = 0, preset } = {}) {
    const msg = { op: "create", name, observation_space: observationSpace, action_space: actionSpace, seed };
    if (config !== undefined) msg.config = config;
    if (preset !== undefined) msg.preset = preset;
    return this.request(msg);
  }

  /** Open a live or saved brain by name. */
  load(name) {
    return this.request({ op: "load", name });
  }

  /** The action for `obs` (an int, or an array for continuous actions). */
  async act(obs, { agent = 0, explore = true, learn } = {}) {
    const msg = { op: "act", obs, agent };
    if (explore !== true) msg.explore = explore;
    if (learn !== undefined) msg.learn = learn;
    return (await this.request(msg)).action;
  }

  /** Report the reward of this agent's last action. */
  async reward(r, { agent = 0, terminal = false, truncated = false, finalObs } = {}) {
    const msg = { op: "reward", r, agent };
    if (terminal) msg.terminal = true;
    if (truncated) msg.truncated = true;
    if (finalObs !== undefined) msg.final_obs = finalObs;
    await this.request(msg);
  }

  /**
   * Report this agent's reward `r` for its last action and act on `obs`: one message and
   * one reply a tick (protocol 1.1). `r` null: act only (the agent's first tick).
   */
  async rewardAct(r, obs, { agent = 0, terminal = false, truncated = false, finalObs } = {}) {
    const msg = { op: "reward_act", obs, agent };
    if (r !== null && r !== undefined) msg.r = r;
    if (terminal) msg.terminal = true;
    if (truncated) msg.truncated = true;
    if (finalObs !== undefined) msg.final_obs = finalObs;
    return (await this.request(msg)).action;
  }

  /** Actions for many bots at once: `obs` is an array of observations. */
  async actBatch(obs, { agents, explore = true, learn } = {}) {
    const msg = { op: "act_batch", obs, explore };
    if (agents !== undefined) msg.agents = agents;
    if (learn !== undefined) msg.learn = learn;
    return (await this.request(msg)).actions;
  }

  /** Rewards for many bots; `terminal`/`truncated` are booleans or arrays of booleans. */
  async rewardBatch(rewards, { agents, terminal = false, truncated = false, finalObs } = {}) {
    const msg = { op: "reward_batch", rewards, terminal, truncated };
    if (agents !== undefined) msg.agents = agents;
    if (finalObs !== undefined) msg.final_obs = finalObs;
    await this.request(msg);
  }

  async explain(obs) {
    return (await this.request({ op: "explain", obs })).explain;
  }

  async plan(args = {}) {
    return (await this.request({ op: "plan", args })).plan;
  }

  stats() {
    return this.request({ op: "stats" });
  }

  async save() {
    return (await this.request({ op: "save" })).path;
  }

  /** Leave the current brain; this connection's pending transitions are dropped. */
  async closeBrain() {
    return (await this.request({ op: "close" })).abandoned;
  }

  close() {
    this.transport.close();
  }
}
