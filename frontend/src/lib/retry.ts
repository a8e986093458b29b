/**
 * Retrying requests through a lost connection.
 *
 * A submit must reach the server exactly once: the caller builds the body
 * (with its `client_event_id`) once, and `retryUntilAnswered` resends that
 * same body until the server answers, so the server's idempotency makes a
 * resend after a lost response harmless. Errors the server answered with
 * (4xx) are not retried; they are the caller's to show.
 */
import { isRetryable } from "../api";

export interface RetryHooks {
  /** Called before each wait, with the attempt number (1 = first retry) and the delay. */
  onRetry?: (attempt: number, delayMs: number, error: unknown) => void;
  /** Called once when an attempt succeeds after at least one failure. */
  onRecovered?: () => void;
  signal?: AbortSignal;
  /** Resolves early when the browser reports it is back online (injectable for tests). */
  waitForOnline?: (signal: AbortSignal) => Promise<void>;
  sleep?: (ms: number, signal: AbortSignal) => Promise<void>;
}

/** 0.5 s, 1 s, 2 s, ... capped at 10 s: quick after a blip, gentle during an outage. */
export function backoffDelay(attempt: number): number {
  return Math.min(10_000, 500 * 2 ** Math.max(0, attempt - 1));
}

function abortError(): DOMException {
  return new DOMException("aborted", "AbortError");
}

export function sleep(ms: number, signal: AbortSignal): Promise<void> {
  return new Promise((resolve, reject) => {
    if (signal.aborted) return reject(abortError());
    const timer = setTimeout(() => {
      signal.removeEventListener("abort", onAbort);
      resolve();
    }, ms);
    const onAbort = (): void => {
      clearTimeout(timer);
      reject(abortError());
    };
    signal.addEventListener("abort", onAbort, { once: true });
  });
}

export function browserOnline(signal: AbortSignal): Promise<void> {
  return new Promise((resolve) => {
    if (typeof window === "undefined") return;
    const done = (): void => {
      window.removeEventListener("online", done);
      signal.removeEventListener("abort", done);
      resolve();
    };
    window.addEventListener("online", done, { once: true });
    signal.addEventListener("abort", done, { once: true });
  });
}

export async function retryUntilAnswered<T>(
  attempt: () => Promise<T>,
  hooks: RetryHooks = {},
): Promise<T> {
  const controller = new AbortController();
  const outer = hooks.signal;
  if (outer) {
    if (outer.aborted) throw abortError();
    outer.addEventListener("abort", () => controller.abort(), { once: true });
  }
  const doSleep = hooks.sleep ?? sleep;
  const online = hooks.waitForOnline ?? browserOnline;
  let failures = 0;
  for (;;) {
    try {
      const result = await attempt();
      if (failures > 0) hooks.onRecovered?.();
      return result;
    } catch (error) {
      if (!isRetryable(error) || controller.signal.aborted) throw error;
      failures += 1;
      const delay = backoffDelay(failures);
      hooks.onRetry?.(failures, delay, error);
      // Whichever comes first: the back-off delay or the browser going online.
      const wake = new AbortController();
      const stop = (): void => wake.abort();
      controller.signal.addEventListener("abort", stop, { once: true });
      try {
        await Promise.race([
          doSleep(delay, wake.signal).catch(() => undefined),
          online(wake.signal),
        ]);
      } finally {
        wake.abort();
        controller.signal.removeEventListener("abort", stop);
      }
      if (controller.signal.aborted) throw abortError();
    }
  }
}

/**
 * A first-in-first-out queue of fire-and-forget events (plays, favorite
 * changes): each is sent in order and resent through outages; an event the
 * server rejects is reported and dropped so it cannot block the ones behind.
 * Events held in an `EventBatch` join the queue when their batch is sent, at
 * the latest when another event is pushed or something waits for the outbox
 * to be idle, so the server sees events in the order they happened.
 */
export class Outbox {
  private readonly queue: Array<{ send: () => Promise<unknown>; label: string }> = [];
  private readonly batches: Array<{ flush: () => void }> = [];
  private running = false;
  private idleWaiters: Array<() => void> = [];

  constructor(
    private readonly hooks: RetryHooks & { onRejected?: (label: string, error: unknown) => void },
  ) {}

  get pending(): number {
    return this.queue.length;
  }

  /** Queue an event after everything held so far (which is queued first, keeping order). */
  push(label: string, send: () => Promise<unknown>): void {
    this.flushHeld();
    this.enqueue(label, send);
  }

  /** Queue an event as it is: what a batch uses to queue itself. */
  enqueue(label: string, send: () => Promise<unknown>): void {
    this.queue.push({ send, label });
    void this.drain();
  }

  /** Hold events in `batch` until it is flushed; `idle()` flushes it first. */
  holdIn(batch: { flush: () => void }): void {
    this.batches.push(batch);
  }

  /** Send every held batch now (the page is being hidden, or a step is about to move on). */
  flushHeld(): void {
    this.batches.forEach((b) => b.flush());
  }

  /** Resolves when everything queued or held so far has been sent (or rejected). */
  idle(): Promise<void> {
    this.flushHeld();
    if (!this.running && this.queue.length === 0) return Promise.resolve();
    return new Promise((resolve) => this.idleWaiters.push(resolve));
  }

  private async drain(): Promise<void> {
    if (this.running) return;
    this.running = true;
    try {
      while (this.queue.length > 0) {
        const next = this.queue[0] as { send: () => Promise<unknown>; label: string };
        try {
          await retryUntilAnswered(next.send, this.hooks);
        } catch (error) {
          if (error instanceof DOMException && error.name === "AbortError") return;
          this.hooks.onRejected?.(next.label, error);
        }
        this.queue.shift();
      }
    } finally {
      this.running = false;
      if (this.queue.length === 0) {
        const waiters = this.idleWaiters;
        this.idleWaiters = [];
        waiters.forEach((w) => w());
      }
    }
  }
}

export interface EventBatchOptions<T> {
  /** What the outbox calls the batch in a report, e.g. "3 viewing records". */
  label: (items: T[]) => string;
  /** Send the held events as one request. */
  send: (items: T[]) => Promise<unknown>;
  /** Send at once when this many are held. */
  maxItems?: number;
  /** Send at the latest this long after the first event was held. */
  maxDelayMs?: number;
  /** Injectable for tests. */
  setTimer?: (run: () => void, ms: number) => unknown;
  clearTimer?: (timer: unknown) => void;
}

/**
 * Events that can wait a few seconds (plays and the clip player's viewing
 * records), held and sent through the outbox as one request: when
 * `maxItems` are held, `maxDelayMs` after the first, when another event is
 * pushed to the outbox, or when the outbox is asked to go idle (before a
 * submit, so they reach the server before the step moves on). Sent one by
 * one, every clip watched made three requests (its play, the player's start
 * and its end); held, a ranking's make one, in the order they happened. The page calls `Outbox.flushHeld()` as it is hidden,
 * and the batch is sent with `keepalive`, so it outlives the page.
 */
export class EventBatch<T> {
  private held: T[] = [];
  private timer: unknown = null;
  private readonly maxItems: number;
  private readonly maxDelayMs: number;
  private readonly setTimer: (run: () => void, ms: number) => unknown;
  private readonly clearTimer: (timer: unknown) => void;

  constructor(
    private readonly outbox: Outbox,
    private readonly options: EventBatchOptions<T>,
  ) {
    this.maxItems = options.maxItems ?? 16;
    this.maxDelayMs = options.maxDelayMs ?? 10_000;
    this.setTimer = options.setTimer ?? ((run, ms) => setTimeout(run, ms));
    this.clearTimer =
      options.clearTimer ?? ((t) => clearTimeout(t as ReturnType<typeof setTimeout>));
    outbox.holdIn(this);
  }

  get pending(): number {
    return this.held.length;
  }

  add(item: T): void {
    this.held.push(item);
    if (this.held.length >= this.maxItems) this.flush();
    else if (this.timer === null) this.timer = this.setTimer(() => this.flush(), this.maxDelayMs);
  }

  /** Queue what is held as one request (nothing when nothing is held). */
  flush(): void {
    if (this.timer !== null) {
      this.clearTimer(this.timer);
      this.timer = null;
    }
    if (this.held.length === 0) return;
    const items = this.held;
    this.held = [];
    this.outbox.enqueue(this.options.label(items), () => this.options.send(items));
  }
}
