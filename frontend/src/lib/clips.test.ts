import { describe, expect, it } from "vitest";
import { ClipStore, describeProgress, progressFraction, retryAfterMs } from "./clips";

function streamResponse(chunks: Uint8Array[], { status = 200, length = true } = {}): Response {
  const total = chunks.reduce((n, c) => n + c.byteLength, 0);
  const body = new ReadableStream<Uint8Array>({
    start(controller) {
      chunks.forEach((c) => controller.enqueue(c));
      controller.close();
    },
  });
  const headers = new Headers({ "Content-Type": "video/mp4" });
  if (length) headers.set("Content-Length", String(total));
  return new Response(body, { status, headers });
}

function makeStore(fetchFn: (url: string) => Promise<Response>, errors: string[] = []) {
  const created: Blob[] = [];
  const revoked: string[] = [];
  const store = new ClipStore({
    fetchFn: (url) => fetchFn(url),
    createObjectUrl: (blob) => {
      created.push(blob);
      return `blob:${created.length}`;
    },
    revokeObjectUrl: (u) => revoked.push(u),
    concurrency: 2,
    onError: (url, message) => errors.push(`${url}: ${message}`),
  });
  return { store, created, revoked };
}

async function settle(store: ClipStore, urls: string[]): Promise<void> {
  for (let i = 0; i < 200; i += 1) {
    if (urls.every((u) => store.get(u)?.status !== "loading")) return;
    await new Promise((r) => setTimeout(r, 1));
  }
  throw new Error("clips did not settle");
}

describe("ClipStore", () => {
  it("fetches clips ahead behind the others, telling the server, until they are needed", async () => {
    const asked: string[] = [];
    const held: Array<() => void> = [];
    const { store } = makeStore(
      (url) =>
        new Promise((resolve) => {
          asked.push(url);
          held.push(() => resolve(streamResponse([new Uint8Array(10)])));
        }),
    );
    // Two at a time: the next trial's clips wait behind the current ones.
    store.preload(["/clips/n1.mp4?sig=1", "/clips/n2.mp4?sig=1"], { ahead: true });
    store.preload(["/clips/c1.mp4?sig=1", "/clips/c2.mp4?sig=1", "/clips/c3.mp4?sig=1"]);
    expect(asked).toEqual(["/clips/n1.mp4?sig=1&ahead=true", "/clips/n2.mp4?sig=1&ahead=true"]);
    held.splice(0).forEach((go) => go());
    await settle(store, ["/clips/n1.mp4?sig=1", "/clips/n2.mp4?sig=1"]);
    expect(asked.slice(2)).toEqual(["/clips/c1.mp4?sig=1", "/clips/c2.mp4?sig=1"]);
    // A clip fetched ahead that is needed now moves to the front and is asked for plainly.
    store.preload(["/clips/n3.mp4?sig=1", "/clips/n4.mp4?sig=1"], { ahead: true });
    store.preload(["/clips/n4.mp4?sig=1"]);
    held.splice(0).forEach((go) => go());
    await new Promise((r) => setTimeout(r, 5));
    expect(asked.slice(4)).toEqual(["/clips/n4.mp4?sig=1", "/clips/c3.mp4?sig=1"]);
    held.splice(0).forEach((go) => go());
    await new Promise((r) => setTimeout(r, 5));
    expect(asked.slice(6)).toEqual(["/clips/n3.mp4?sig=1&ahead=true"]);
    held.splice(0).forEach((go) => go());
  });

  it("loads a clip completely into a blob and reports progress on the way", async () => {
    const seen: string[] = [];
    const { store, created } = makeStore(async () =>
      streamResponse([new Uint8Array(300), new Uint8Array(700)]),
    );
    store.subscribe(() => seen.push(describeProgress(store.get("/clips/a.mp4"))));
    store.preload(["/clips/a.mp4"]);
    await settle(store, ["/clips/a.mp4"]);
    const state = store.get("/clips/a.mp4");
    expect(state).toEqual({ status: "loaded", object_url: "blob:1", bytes: 1000 });
    expect(store.isLoaded("/clips/a.mp4")).toBe(true);
    expect(created[0]?.size).toBe(1000);
    expect(seen).toContain("Loading 30%");
    expect(seen.at(-1)).toBe("Loaded");
  });

  it("marks a missing clip as failed, names the cause and logs it", async () => {
    const errors: string[] = [];
    const { store } = makeStore(async () => new Response("nope", { status: 404 }), errors);
    store.preload(["/clips/missing.mp4"]);
    await settle(store, ["/clips/missing.mp4"]);
    expect(store.get("/clips/missing.mp4")).toEqual({
      status: "error",
      message: "the clip was not found (HTTP 404)",
    });
    expect(errors).toEqual(["/clips/missing.mp4: the clip was not found (HTTP 404)"]);
  });

  it("reports an expired link so that the session document can be fetched again", async () => {
    const expired: string[] = [];
    const store = new ClipStore({
      fetchFn: async () => new Response("{}", { status: 403 }),
      onLinkExpired: (url) => expired.push(url),
    });
    store.preload(["/clips/old.mp4?p=k&exp=1&sig=s"]);
    await settle(store, ["/clips/old.mp4?p=k&exp=1&sig=s"]);
    expect(expired).toEqual(["/clips/old.mp4?p=k&exp=1&sig=s"]);
    expect(store.get("/clips/old.mp4?p=k&exp=1&sig=s")).toEqual({
      status: "error",
      message: "the clip link has expired (HTTP 403)",
    });
  });

  it("treats a dropped connection and an empty body as failures", async () => {
    const { store } = makeStore(async (url) => {
      if (url.includes("drop")) throw new TypeError("Failed to fetch");
      return streamResponse([]);
    });
    store.preload(["/drop.mp4", "/empty.mp4"]);
    await settle(store, ["/drop.mp4", "/empty.mp4"]);
    expect(store.get("/drop.mp4")).toEqual({ status: "error", message: "the connection failed" });
    expect(store.get("/empty.mp4")).toEqual({ status: "error", message: "the clip is empty" });
  });

  it("retries a failed clip and succeeds when the server recovers", async () => {
    let calls = 0;
    const { store } = makeStore(async () => {
      calls += 1;
      return calls === 1 ? new Response("", { status: 500 }) : streamResponse([new Uint8Array(10)]);
    });
    store.preload(["/c.mp4"]);
    await settle(store, ["/c.mp4"]);
    expect(store.get("/c.mp4")?.status).toBe("error");
    store.retry("/c.mp4");
    await settle(store, ["/c.mp4"]);
    expect(store.get("/c.mp4")?.status).toBe("loaded");
    expect(calls).toBe(2);
  });

  it("asks again for a clip still rendering, as Retry-After says, until it is there", async () => {
    let calls = 0;
    const pauses: number[] = [];
    const store = new ClipStore({
      fetchFn: async () => {
        calls += 1;
        if (calls <= 2) {
          return new Response("{}", { status: 503, headers: { "Retry-After": "2" } });
        }
        return streamResponse([new Uint8Array(4)]);
      },
      createObjectUrl: () => "blob:1",
      sleep: async (ms) => {
        pauses.push(ms);
      },
    });
    store.preload(["/r.mp4"]);
    await settle(store, ["/r.mp4"]);
    expect(store.get("/r.mp4")).toEqual({ status: "loaded", object_url: "blob:1", bytes: 4 });
    expect(pauses).toEqual([2000, 2000]);
  });

  it("gives up on a clip that stays unrendered and says so", async () => {
    const errors: string[] = [];
    const store = new ClipStore({
      fetchFn: async () => new Response("{}", { status: 503, headers: { "Retry-After": "5" } }),
      sleep: async () => {},
      maxRenderWaitMs: 12_000,
      onError: (url, message) => errors.push(`${url}: ${message}`),
    });
    store.preload(["/slow.mp4"]);
    await settle(store, ["/slow.mp4"]);
    expect(store.get("/slow.mp4")).toEqual({
      status: "error",
      message: "the clip is still being prepared (HTTP 503)",
    });
    expect(errors).toEqual(["/slow.mp4: the clip is still being prepared (HTTP 503)"]);
  });

  it("does not wait for a clip the server cannot render (its clip cache is unwritable)", async () => {
    const errors: string[] = [];
    let calls = 0;
    const store = new ClipStore({
      fetchFn: async () => {
        calls += 1;
        const body = { detail: "cannot write its clip cache", code: "clip_cache_unwritable" };
        return new Response(JSON.stringify(body), { status: 503 });
      },
      sleep: async () => {},
      onError: (url, message) => errors.push(`${url}: ${message}`),
    });
    store.preload(["/stuck.mp4"]);
    await settle(store, ["/stuck.mp4"]);
    const message = "the server cannot prepare this clip (HTTP 503 clip_cache_unwritable)";
    expect(store.get("/stuck.mp4")).toEqual({ status: "error", message });
    expect(errors).toEqual([`/stuck.mp4: ${message}`]);
    expect(calls).toBe(1);
  });

  it("reads Retry-After as seconds or a date, within bounds", () => {
    expect(retryAfterMs("3")).toBe(3000);
    expect(retryAfterMs(null)).toBe(2000);
    expect(retryAfterMs("soon")).toBe(2000);
    expect(retryAfterMs("86400")).toBe(60_000);
    const now = Date.parse("2026-12-13T10:00:00Z");
    expect(retryAfterMs("Sun, 13 Dec 2026 10:00:04 GMT", now)).toBe(4000);
    expect(retryAfterMs("Sun, 13 Dec 2026 09:00:00 GMT", now)).toBe(0);
  });

  it("fetches each clip once, however often it is preloaded", async () => {
    let calls = 0;
    const { store } = makeStore(async () => {
      calls += 1;
      return streamResponse([new Uint8Array(5)]);
    });
    store.preload(["/x.mp4", "/x.mp4", null, undefined]);
    store.preload(["/x.mp4"]);
    await settle(store, ["/x.mp4"]);
    expect(calls).toBe(1);
  });

  it("never runs more downloads at once than its concurrency", async () => {
    let active = 0;
    let peak = 0;
    const { store } = makeStore(async () => {
      active += 1;
      peak = Math.max(peak, active);
      await new Promise((r) => setTimeout(r, 5));
      active -= 1;
      return streamResponse([new Uint8Array(1)]);
    });
    const urls = ["/1", "/2", "/3", "/4", "/5"];
    store.preload(urls);
    await settle(store, urls);
    expect(peak).toBe(2);
    expect(urls.every((u) => store.isLoaded(u))).toBe(true);
  });

  it("release frees the blobs of clips no longer shown", async () => {
    const { store, revoked } = makeStore(async () => streamResponse([new Uint8Array(3)]));
    store.preload(["/keep", "/drop"]);
    await settle(store, ["/keep", "/drop"]);
    store.release(["/keep"]);
    expect(store.get("/drop")).toBeUndefined();
    expect(store.isLoaded("/keep")).toBe(true);
    expect(revoked).toHaveLength(1);
  });

  it("shows progress without a Content-Length as bytes", () => {
    expect(describeProgress({ status: "loading", loaded_bytes: 2048, total_bytes: null })).toBe(
      "Loading 2 kB",
    );
    expect(describeProgress({ status: "loading", loaded_bytes: 0, total_bytes: null })).toBe(
      "Preparing clip",
    );
    expect(progressFraction({ status: "loading", loaded_bytes: 5, total_bytes: 10 })).toBe(0.5);
    expect(progressFraction({ status: "loading", loaded_bytes: 5, total_bytes: null })).toBeNull();
  });
});
