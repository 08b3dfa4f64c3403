/* FDS Planner, in viser's page (put there by app/classroom.py after static/controls.js).
 *
 * The window's size in CSS pixels, for framing the map.  viser's client reports its canvas in device pixels
 * (CSS pixels x devicePixelRatio x its own adaptive factor), while the control panels the view keeps clear
 * of are sized in CSS pixels: on a Retina screen the server would frame the map as if the window were twice
 * as wide, under the panels.  So the page keeps a cookie "fds_view=<width>x<height>@<ratio>" (CSS pixels, and
 * the drawing's pixels per CSS pixel: viser's fixedDpr when the address sets it, else devicePixelRatio),
 * written before viser's script opens its websocket, whose handshake carries it to the server (app/camera.py
 * reads it), and kept current on every resize for the next connection (a reload, a reconnect).
 */
(function () {
  "use strict";

  function ratio() {
    var fixed = parseFloat(new URLSearchParams(window.location.search).get("fixedDpr") || "");
    return fixed > 0 ? fixed : window.devicePixelRatio || 1;
  }

  function write() {
    var w = Math.round(window.innerWidth);
    var h = Math.round(window.innerHeight);
    if (!(w > 0 && h > 0)) return;
    var r = Math.round(ratio() * 1000) / 1000;
    document.cookie = "fds_view=" + w + "x" + h + "@" + r + "; Path=/; SameSite=Strict";
  }

  write();
  window.addEventListener("resize", write);
})();
