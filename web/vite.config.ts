import { defineConfig } from "vite";

// `npm run build -- --outDir DIR` (CMake gives build/web); `npm run dev` for
// work on the viewer against a server on :8080.
export default defineConfig({
  build: { outDir: "dist", emptyOutDir: true, chunkSizeWarningLimit: 1024 },
  server: { proxy: { "/api": "http://127.0.0.1:8080", "/ws": { target: "ws://127.0.0.1:8080", ws: true } } },
  test: { include: ["tests/**/*.test.ts"], environment: "node" },
});
