// Types of navbot.js, the navbot serve client (protocol 1.0, see docs/readme/serve.md).

export const PROTOCOL_VERSION: string;

/** A box of reals (observations, continuous actions) or a finite action set. */
export type Space =
  | { low: number[]; high: number[]; names?: string[]; kind?: "box" }
  | { n: number; values?: number[]; kind?: "discrete" };

/** An agent id: an int or a string of at most 64 characters, namespaced per connection. */
export type AgentId = number | string;

/** An action: an index for a discrete action space, a vector for a box. */
export type Action = number | number[];

export interface ConnectOptions {
  host?: string;
  port?: number;
  token?: string;
  /** a WebSocket URL: use the browser transport instead of TCP */
  url?: string;
  version?: string;
}

export interface Transport {
  send(text: string): void;
  close(): void;
  onLine: (line: string) => void;
  onClose: (err: Error) => void;
}

export interface Reply {
  ok: boolean;
  id?: number | string | boolean | null;
  [field: string]: unknown;
}

export interface BrainStats {
  name: string;
  learner: string;
  cases: number;
  bytes: number;
  ticks: number;
  queries: number;
  transitions: number;
  terminals: number;
  truncations: number;
  dropped: number;
  clipped: number;
  pending: number;
  abandoned: number;
  connections: number;
  saves: number;
  [field: string]: unknown;
}

export interface StatsReply extends Reply {
  server: { brains: string[]; connections: number; connections_total: number; requests: number; errors: number; internal_errors: number };
  connection: { id: number; requests: number; errors: number; brains: string[]; agents?: number };
  brain?: BrainStats;
}

export class NavBotError extends Error {
  constructor(code: string, message: string);
  /** one of: malformed, too_large, rate_limited, version, unauthorized, hello_required,
   * unknown_op, bad_request, bad_value, no_brain, exists, limit, unsupported, no_store, internal */
  code: string;
}

export function tcpTransport(host: string, port: number): Promise<Transport>;
export function webSocketTransport(url: string): Promise<Transport>;

export class NavBotClient {
  constructor(transport: Transport);
  static connect(options?: ConnectOptions): Promise<NavBotClient>;
  hello: Reply;
  request(msg: Record<string, unknown>): Promise<Reply>;
  create(
    name: string,
    observationSpace: Space,
    actionSpace: Space,
    options?: { config?: Record<string, unknown>; seed?: number; preset?: string },
  ): Promise<Reply & { brain: string; source: "new" | "live" | "saved" }>;
  load(name: string): Promise<Reply & { brain: string; source: "live" | "saved" }>;
  act(obs: number[], options?: { agent?: AgentId; explore?: boolean; learn?: boolean }): Promise<Action>;
  reward(
    r: number,
    options?: { agent?: AgentId; terminal?: boolean; truncated?: boolean; finalObs?: number[] },
  ): Promise<void>;
  /** reward the agent's last action, then act on obs: one message a tick (protocol 1.1) */
  rewardAct(
    r: number | null,
    obs: number[],
    options?: { agent?: AgentId; terminal?: boolean; truncated?: boolean; finalObs?: number[] },
  ): Promise<Action>;
  actBatch(
    obs: number[][],
    options?: { agents?: AgentId[]; explore?: boolean; learn?: boolean },
  ): Promise<Action[]>;
  rewardBatch(
    rewards: number[],
    options?: {
      agents?: AgentId[];
      terminal?: boolean | boolean[];
      truncated?: boolean | boolean[];
      finalObs?: number[][];
    },
  ): Promise<void>;
  explain(obs: number[]): Promise<Record<string, unknown>>;
  plan(args?: Record<string, unknown>): Promise<unknown>;
  stats(): Promise<StatsReply>;
  save(): Promise<string>;
  closeBrain(): Promise<number>;
  close(): void;
}
