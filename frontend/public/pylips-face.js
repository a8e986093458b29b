/*
 * PrefLab's bridge to PyLips' canvas face (canvasFace.js, loaded just before this file from
 * the installed pylips package). The participant app frames this page and posts each item's
 * face parameters; they are merged into PyLips' global `params`, which its animation loop
 * draws on the next frame, and the app is told once the face is on screen.
 *
 * PyLips' idle gaze and blinking run only while no `gui` (its face editor) exists on the
 * page. A study's faces are compared as drawn with every action unit at 0 (the neutral
 * expression the domain is defined by), so this page declares one to keep them still.
 */
/* global params */
// eslint-disable-next-line no-unused-vars, no-var
var gui = null;

(function () {
  "use strict";
  var origin = window.location.origin;
  document.documentElement.style.overflow = "hidden";
  document.body.style.margin = "0";

  function tell(message) {
    if (window.parent !== window) window.parent.postMessage(message, origin);
  }

  window.addEventListener("message", function (event) {
    var data = event.data;
    if (event.origin !== origin || !data || data.type !== "preflab:pylips-face") return;
    if (typeof params !== "object") {
      tell({ type: "preflab:pylips-face:error", id: data.id, message: "canvasFace.js did not load" });
      return;
    }
    Object.assign(params, data.parameters);
    // PyLips redraws on every animation frame: two frames on, the new face is on screen.
    window.requestAnimationFrame(function () {
      window.requestAnimationFrame(function () {
        tell({ type: "preflab:pylips-face:drawn", id: data.id });
      });
    });
  });

  // Registered after canvasFace.js's own handler, so its canvas exists by then.
  document.addEventListener("DOMContentLoaded", function () {
    if (typeof params !== "object" || !document.querySelector("canvas")) {
      tell({ type: "preflab:pylips-face:error", id: null, message: "canvasFace.js did not load" });
      return;
    }
    tell({ type: "preflab:pylips-face:ready" });
  });
})();
