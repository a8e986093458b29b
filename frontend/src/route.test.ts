import { describe, expect, it } from "vitest";
import { adminPath, routeOf } from "./route";

describe("routes", () => {
  it("finds the participant token in /p/{token}", () => {
    expect(routeOf("/p/abc123")).toEqual({ app: "participant", token: "abc123" });
    expect(routeOf("/p/abc123/")).toEqual({ app: "participant", token: "abc123" });
    expect(routeOf("/p/")).toEqual({ app: "none" });
  });

  it("maps admin sub-paths to views and back", () => {
    for (const path of [
      "/admin",
      "/admin/studies/4",
      "/admin/studies/4/analysis",
      "/admin/studies/4/participants/9",
    ]) {
      const route = routeOf(path);
      expect(route.app).toBe("admin");
      if (route.app === "admin") expect(adminPath(route.view)).toBe(path);
    }
    expect(routeOf("/admin/whatever")).toEqual({ app: "admin", view: { name: "studies" } });
  });

  it("leaves other paths alone", () => {
    expect(routeOf("/")).toEqual({ app: "none" });
  });
});
