import react from "@vitejs/plugin-react";
import { defineConfig } from "vitest/config";

// The study server serves dist/index.html at /p/{token} and /admin and the
// bundle at /assets/..., so the base is the site root. `npm run dev` proxies
// the API and clips to a server started with `preflab serve --dev`.
const backend = process.env.PREFLAB_DEV_BACKEND ?? "http://127.0.0.1:8000";

export default defineConfig({
  base: "/",
  plugins: [react()],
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
