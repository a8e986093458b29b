import { describe, expect, it, vi } from "vitest";
import { ApiError, NetworkError } from "../api";
import { EventBatch, Outbox, backoffDelay, retryUntilAnswered } from "./retry";

const instant = {
  sleep: () => Promise.resolve(),
  waitForOnline: () => new Promise<void>(() => undefined),
};

describe("retryUntilAnswered", () => {
  it("resends the same attempt through network errors and reports recovery once", async () => {
    const bodies: string[] = [];
    let calls = 0;
    const onRetry = vi.fn();
    const onRecovered = vi.fn();
    const result = await retryUntilAnswered(
      async () => {
        calls += 1;
        bodies.push("event-1");
        if (calls < 3) throw new NetworkError("down");
        return "ok";
      },
      { ...instant, onRetry, onRecovered },
    );
    expect(result).toBe("ok");
    expect(calls).toBe(3);
    expect(new Set(bodies)).toEqual(new Set(["event-1"]));
    expect(onRetry.mock.calls.map((c) => c[0])).toEqual([1, 2]);
    expect(onRecovered).toHaveBeenCalledTimes(1);
  });

  it("retries gateway errors but not answers from the application", async () => {
    let calls = 0;
    await expect(
      retryUntilAnswered(async () => {
        calls += 1;
        if (calls === 1) throw new ApiError(503, "unavailable", [], null);
        throw new ApiError(422, "not a permutation", [], null);
      }, instant),
    ).rejects.toMatchObject({ status: 422 });
    expect(calls).toBe(2);
  });

  it("does not report recovery when the first attempt succeeds", async () => {
    const onRecovered = vi.fn();
    await retryUntilAnswered(async () => 1, { ...instant, onRecovered });
    expect(onRecovered).not.toHaveBeenCalled();
  });

  it("wakes up early when the browser comes back online", async () => {
    let calls = 0;
    let goOnline: () => void = () => undefined;
    const online = new Promise<void>((resolve) => {
      goOnline = resolve;
    });
    const done = retryUntilAnswered(
      async () => {
        calls += 1;
        if (calls === 1) throw new NetworkError("down");
        return "ok";
      },
      { sleep: () => new Promise<void>(() => undefined), waitForOnline: () => online },
    );
    await Promise.resolve();
    goOnline();
    await expect(done).resolves.toBe("ok");
  });

  it("stops when aborted", async () => {
    const controller = new AbortController();
    const done = retryUntilAnswered(
      async () => {
        controller.abort();
        throw new NetworkError("down");
      },
      { ...instant, signal: controller.signal },
    );
    await expect(done).rejects.toThrow();
  });

  it("backs off exponentially up to ten seconds", () => {
    expect([1, 2, 3, 4, 5, 6, 7, 10].map(backoffDelay)).toEqual([
      500, 1000, 2000, 4000, 8000, 10000, 10000, 10000,
    ]);
  });
});

describe("Outbox", () => {
  it("sends events in order, one at a time, through outages", async () => {
    const sent: string[] = [];
    let failNext = true;
    let inFlight = 0;
    const outbox = new Outbox(instant);
    for (const name of ["play A", "favorite B", "play C"]) {
      outbox.push(name, async () => {
        inFlight += 1;
        expect(inFlight).toBe(1);
        await Promise.resolve();
        inFlight -= 1;
        if (failNext) {
          failNext = false;
          throw new NetworkError("down");
        }
        sent.push(name);
      });
    }
    await outbox.idle();
    expect(sent).toEqual(["play A", "favorite B", "play C"]);
    expect(outbox.pending).toBe(0);
  });

  it("reports and drops an event the server refuses, then carries on", async () => {
    const sent: string[] = [];
    const rejected: string[] = [];
    const outbox = new Outbox({ ...instant, onRejected: (label) => rejected.push(label) });
    outbox.push("stale play", async () => {
      throw new ApiError(409, "query moved on", [], null);
    });
    outbox.push("favorite", async () => {
      sent.push("favorite");
    });
    await outbox.idle();
    expect(rejected).toEqual(["stale play"]);
    expect(sent).toEqual(["favorite"]);
  });

  it("is idle at once when nothing is queued", async () => {
    await expect(new Outbox(instant).idle()).resolves.toBeUndefined();
  });
});

describe("EventBatch", () => {
  /** A batch on a hand-driven clock: `fire()` runs the pending timer, if any. */
  function manual(maxItems = 3) {
    const outbox = new Outbox(instant);
    const sent: number[][] = [];
    let pendingTimer: (() => void) | null = null;
    let delay = 0;
    const batch = new EventBatch<number>(outbox, {
      label: (items) => `${items.length} records`,
      send: async (items) => {
        sent.push(items);
      },
      maxItems,
      maxDelayMs: 10_000,
      setTimer: (run, ms) => {
        pendingTimer = run;
        delay = ms;
        return run;
      },
      clearTimer: (t) => {
        if (pendingTimer === t) pendingTimer = null;
      },
    });
    const fire = (): void => {
      const run = pendingTimer;
      pendingTimer = null;
      run?.();
    };
    return { outbox, batch, sent, fire, timerSet: () => pendingTimer !== null, delay: () => delay };
  }

  it("holds events and sends them as one request when the delay is up", async () => {
    const { outbox, batch, sent, fire, timerSet, delay } = manual();
    batch.add(1);
    batch.add(2);
    expect(sent).toEqual([]);
    expect(batch.pending).toBe(2);
    expect(timerSet()).toBe(true);
    expect(delay()).toBe(10_000);
    fire();
    await outbox.idle();
    expect(sent).toEqual([[1, 2]]);
    expect(batch.pending).toBe(0);
  });

  it("sends at once when full, and starts a new delay for what follows", async () => {
    const { outbox, batch, sent, timerSet } = manual(3);
    [1, 2, 3, 4].forEach((n) => batch.add(n));
    expect(timerSet()).toBe(true); // for the 4th
    await Promise.resolve();
    expect(sent[0]).toEqual([1, 2, 3]);
    await outbox.idle(); // waiting for the outbox sends what is held
    expect(sent).toEqual([[1, 2, 3], [4]]);
    expect(timerSet()).toBe(false);
  });

  it("goes before any event pushed after it, in the order they happened", async () => {
    const { outbox, batch, sent } = manual();
    const order: string[] = [];
    batch.add(1);
    outbox.push("favorite", async () => {
      order.push(`favorite after ${sent.length} batches`);
    });
    await outbox.idle();
    expect(order).toEqual(["favorite after 1 batches"]);
    expect(sent).toEqual([[1]]);
  });

  it("resends a batch through an outage, and sends nothing when nothing is held", async () => {
    const outbox = new Outbox(instant);
    const attempts: number[][] = [];
    const batch = new EventBatch<number>(outbox, {
      label: () => "records",
      send: async (items) => {
        attempts.push(items);
        if (attempts.length === 1) throw new NetworkError("down");
      },
      setTimer: () => null,
      clearTimer: () => undefined,
    });
    await outbox.idle();
    expect(attempts).toEqual([]);
    batch.add(7);
    batch.add(8);
    await outbox.idle();
    expect(attempts).toEqual([
      [7, 8],
      [7, 8],
    ]);
  });
});
