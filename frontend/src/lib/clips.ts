/**
 * Clip preloading. Each clip is fetched once into a Blob and played from an
 * object URL, so "loaded" means the whole file is in the browser: the
 * participant can compare candidates without waiting for buffering, and a
 * candidate can be ranked only once its clip is really there.
 *
 * The store is a small observable (for React's useSyncExternalStore): one
 * entry per clip URL with its state and byte progress. It holds any media
 * file the same way (video, image, audio).
 *
 * Clips fetched ahead of the screen that shows them (`preload(urls, {ahead:
 * true})`, the session document's `prefetch_urls`) queue behind the others
 * and tell the server so (`ahead=true`), which renders them behind the clips
 * someone is waiting for.
 */
import type { Fetch } from "../api";

export type ClipState =
  | { status: "loading"; loaded_bytes: number; total_bytes: number | null }
  | { status: "loaded"; object_url: string; bytes: number }
  | { status: "error"; message: string };

export interface ClipStoreOptions {
  fetchFn?: Fetch;
  createObjectUrl?: (blob: Blob) => string;
  revokeObjectUrl?: (url: string) => void;
  /** Clips fetched at the same time; more would only split the bandwidth. */
  concurrency?: number;
  onError?: (clipUrl: string, message: string) => void;
  /**
   * A clip link the server no longer accepts (HTTP 403: links are signed and expire); the
   * session document has fresh ones, so the app fetches it again.
   */
  onLinkExpired?: (clipUrl: string) => void;
  /**
   * How long to keep asking for a clip the server is still rendering (HTTP 503
   * with Retry-After) before showing it as failed, in milliseconds.
   */
  maxRenderWaitMs?: number;
  /** Waits `ms` (rejecting when `signal` aborts); replaceable in tests. */
  sleep?: (ms: number, signal: AbortSignal) => Promise<void>;
}

/** The `code` of a JSON error answer (read from a copy, so the answer stays unread), or null. */
async function errorCode(response: Response): Promise<string | null> {
  try {
    const body: unknown = await response.clone().json();
    const code = (body as { code?: unknown } | null)?.code;
    return typeof code === "string" ? code : null;
  } catch {
    return null;
  }
}

/** Milliseconds a Retry-After header asks for (seconds, or an HTTP date); 2 s if absent. */
export function retryAfterMs(header: string | null, now: number = Date.now()): number {
  const fallback = 2000;
  if (!header) return fallback;
  const seconds = Number(header);
  if (Number.isFinite(seconds) && seconds >= 0) return Math.min(seconds * 1000, 60_000);
  const date = Date.parse(header);
  return Number.isNaN(date) ? fallback : Math.min(Math.max(date - now, 0), 60_000);
}

function abortableSleep(ms: number, signal: AbortSignal): Promise<void> {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(resolve, ms);
    signal.addEventListener(
      "abort",
      () => {
        clearTimeout(timer);
        reject(new DOMException("aborted", "AbortError"));
      },
      { once: true },
    );
  });
}

export function describeProgress(state: ClipState | undefined): string {
  if (!state) return "Waiting to load";
  switch (state.status) {
    case "loaded":
      return "Loaded";
    case "error":
      return `Failed: ${state.message}`;
    case "loading": {
      if (state.total_bytes && state.total_bytes > 0) {
        return `Loading ${Math.floor((100 * state.loaded_bytes) / state.total_bytes)}%`;
      }
      return state.loaded_bytes > 0
        ? `Loading ${Math.round(state.loaded_bytes / 1024)} kB`
        : "Preparing clip";
    }
  }
}

/** Fraction 0..1 for a progress bar, or null when the size is unknown. */
export function progressFraction(state: ClipState | undefined): number | null {
  if (!state) return 0;
  if (state.status === "loaded") return 1;
  if (state.status === "error") return null;
  if (!state.total_bytes) return null;
  return Math.min(1, state.loaded_bytes / state.total_bytes);
}

export class ClipStore {
  private readonly states = new Map<string, ClipState>();
  private readonly listeners = new Set<() => void>();
  private readonly waiting: string[] = [];
  private readonly controllers = new Map<string, AbortController>();
  private readonly ahead = new Set<string>();
  private active = 0;
  private version = 0;
  private readonly fetchFn: Fetch;
  private readonly createObjectUrl: (blob: Blob) => string;
  private readonly revokeObjectUrl: (url: string) => void;
  private readonly concurrency: number;
  private readonly maxRenderWaitMs: number;
  private readonly sleep: (ms: number, signal: AbortSignal) => Promise<void>;

  constructor(private readonly options: ClipStoreOptions = {}) {
    this.fetchFn = options.fetchFn ?? ((input, init) => globalThis.fetch(input, init));
    this.createObjectUrl = options.createObjectUrl ?? ((blob) => URL.createObjectURL(blob));
    this.revokeObjectUrl = options.revokeObjectUrl ?? ((url) => URL.revokeObjectURL(url));
    this.concurrency = options.concurrency ?? 3;
    this.maxRenderWaitMs = options.maxRenderWaitMs ?? 180_000;
    this.sleep = options.sleep ?? abortableSleep;
  }

  subscribe = (listener: () => void): (() => void) => {
    this.listeners.add(listener);
    return () => this.listeners.delete(listener);
  };

  /** Changes whenever any clip's state changes (the useSyncExternalStore snapshot). */
  getVersion = (): number => this.version;

  get(url: string): ClipState | undefined {
    return this.states.get(url);
  }

  isLoaded(url: string): boolean {
    return this.states.get(url)?.status === "loaded";
  }

  private set(url: string, state: ClipState): void {
    this.states.set(url, state);
    this.version += 1;
    this.listeners.forEach((l) => l());
  }

  /** Queue clips for loading; ones already loaded or loading are left alone. */
  preload(urls: readonly (string | null | undefined)[], options: { ahead?: boolean } = {}): void {
    for (const url of urls) {
      if (!url) continue;
      if (this.states.has(url)) {
        // Needed now: a clip fetched ahead is asked for as such from here on, and goes to
        // the front if it is still waiting.
        if (!options.ahead && this.ahead.delete(url)) {
          const i = this.waiting.indexOf(url);
          if (i >= 0) {
            this.waiting.splice(i, 1);
            this.waiting.unshift(url);
          }
        }
        continue;
      }
      this.set(url, { status: "loading", loaded_bytes: 0, total_bytes: null });
      if (options.ahead) {
        this.ahead.add(url);
        this.waiting.push(url);
      } else {
        // Ahead of any clip fetched ahead that is still waiting.
        const firstAhead = this.waiting.findIndex((u) => this.ahead.has(u));
        if (firstAhead < 0) this.waiting.push(url);
        else this.waiting.splice(firstAhead, 0, url);
      }
    }
    this.pump();
  }

  /** Load a failed clip again. */
  retry(url: string): void {
    const state = this.states.get(url);
    if (state && state.status !== "error") return;
    this.states.delete(url);
    this.preload([url]);
  }

  /** Forget every clip not in `keep`, freeing its memory and cancelling its download. */
  release(keep: readonly (string | null | undefined)[]): void {
    const kept = new Set(keep.filter((u): u is string => !!u));
    for (const [url, state] of [...this.states]) {
      if (kept.has(url)) continue;
      this.controllers.get(url)?.abort();
      if (state.status === "loaded") this.revokeObjectUrl(state.object_url);
      this.states.delete(url);
      this.ahead.delete(url);
      const i = this.waiting.indexOf(url);
      if (i >= 0) this.waiting.splice(i, 1);
    }
    this.version += 1;
    this.listeners.forEach((l) => l());
  }

  private pump(): void {
    while (this.active < this.concurrency && this.waiting.length > 0) {
      const url = this.waiting.shift() as string;
      this.active += 1;
      void this.load(url).finally(() => {
        this.active -= 1;
        this.pump();
      });
    }
  }

  private async load(url: string): Promise<void> {
    const controller = new AbortController();
    this.controllers.set(url, controller);
    try {
      // A clip the server is still rendering comes back 503 with Retry-After:
      // ask again as told (the state stays "Preparing clip") until it is there.
      let waited = 0;
      const target = this.ahead.has(url) ? `${url}${url.includes("?") ? "&" : "?"}ahead=true` : url;
      let response = await this.fetchFn(target, { signal: controller.signal });
      while (response.status === 503 && waited < this.maxRenderWaitMs) {
        // Not rendering, and never will until the server is fixed: asking again cannot help.
        if ((await errorCode(response)) === "clip_cache_unwritable") {
          throw new Error("the server cannot prepare this clip (HTTP 503 clip_cache_unwritable)");
        }
        const pause = retryAfterMs(response.headers.get("Retry-After"));
        await this.sleep(pause, controller.signal);
        waited += pause;
        // Needed now (the screen showing it has come): asked for as such.
        const again = this.ahead.has(url) ? target : url;
        response = await this.fetchFn(again, { signal: controller.signal });
      }
      if (response.status === 503) throw new Error("the clip is still being prepared (HTTP 503)");
      if (response.status === 403) {
        this.options.onLinkExpired?.(url);
        throw new Error("the clip link has expired (HTTP 403)");
      }
      if (!response.ok) {
        throw new Error(
          response.status === 404 ? "the clip was not found (HTTP 404)" : `HTTP ${response.status}`,
        );
      }
      const header = response.headers.get("Content-Length");
      const total = header && Number(header) > 0 ? Number(header) : null;
      const type = response.headers.get("Content-Type") ?? "video/mp4";
      const chunks: Uint8Array[] = [];
      let loaded = 0;
      if (response.body) {
        const reader = response.body.getReader();
        for (;;) {
          const { done, value } = await reader.read();
          if (done) break;
          chunks.push(value);
          loaded += value.byteLength;
          if (this.states.has(url)) {
            this.set(url, { status: "loading", loaded_bytes: loaded, total_bytes: total });
          }
        }
      } else {
        const buffer = new Uint8Array(await response.arrayBuffer());
        chunks.push(buffer);
        loaded = buffer.byteLength;
      }
      if (loaded === 0) throw new Error("the clip is empty");
      if (!this.states.has(url)) return; // released while loading
      const blob = new Blob(chunks as BlobPart[], { type });
      const objectUrl = this.createObjectUrl(blob);
      this.set(url, { status: "loaded", object_url: objectUrl, bytes: loaded });
      // For the browser benchmark (benchmarks/clips_ready.py): when each file was in.
      performance.mark("preflab:clip-loaded", { detail: { url, object_url: objectUrl } });
    } catch (error) {
      if (controller.signal.aborted || !this.states.has(url)) return;
      const message =
        error instanceof TypeError
          ? "the connection failed"
          : error instanceof Error
            ? error.message
            : String(error);
      this.set(url, { status: "error", message });
      this.options.onError?.(url, message);
    } finally {
      this.controllers.delete(url);
    }
  }
}
