import { copyFileSync, mkdirSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import react from "@vitejs/plugin-react";
import type { Plugin } from "vite";
import { defineConfig } from "vitest/config";

const here = dirname(fileURLToPath(import.meta.url));

/**
 * The API docs page's files, into dist/api-docs: Swagger UI from the installed
 * swagger-ui-dist package and the page's own script. The study server serves them at
 * /docs/... under its Content-Security-Policy, so the docs load nothing from elsewhere.
 */
function apiDocs(): Plugin {
  const files: [string, string][] = [
    ["node_modules/swagger-ui-dist/swagger-ui-bundle.js", "swagger-ui-bundle.js"],
    ["node_modules/swagger-ui-dist/swagger-ui.css", "swagger-ui.css"],
    ["node_modules/swagger-ui-dist/LICENSE", "LICENSE"],
    ["api-docs/init.js", "init.js"],
  ];
  return {
    name: "preflab-api-docs",
    apply: "build",
    closeBundle() {
      const out = join(here, "dist", "api-docs");
      mkdirSync(out, { recursive: true });
      for (const [from, to] of files) copyFileSync(join(here, from), join(out, to));
    },
  };
}

// The study server serves dist/index.html at /p/{token} and /admin and the
// bundle at /assets/..., so the base is the site root. `npm run dev` proxies
// the API and clips to a server started with `preflab serve --dev`.
const backend = process.env.PREFLAB_DEV_BACKEND ?? "http://127.0.0.1:8000";

export default defineConfig({
  base: "/",
  plugins: [react(), apiDocs()],
  build: {
    outDir: "dist",
    emptyOutDir: true,
    target: "es2020",
    sourcemap: true,
  },
  server: {
    proxy: {
      "/api": backend,
      "/clips": backend,
    },
  },
  test: {
    include: ["src/**/*.test.ts"],
    environment: "node",
  },
});
