/* FDS Planner, in viser's page (put there by app/classroom.py, ahead of viser's own script).
 *
 * 1. The token leaves the address bar: the page that carried it has set the cookie, which the websocket
 *    and later page loads present instead (so a projector or a shared screen does not show it).
 * 2. A tab that lost its server says so, and keeps trying to reconnect, even while it is not the focused
 *    window (viser's client retries only while focused).  On reconnecting, the server reads the scenario
 *    this browser keeps and loads it again.
 *
 * viser talks to its server from a Web Worker; the page sees "connected" and "closed" messages from it.
 * The Worker constructor is wrapped to listen to those (and to ask the worker to retry), nothing else.
 */
(function () {
  "use strict";

  try {
    var url = new URL(window.location.href);
    if (url.searchParams.has("token")) {
      url.searchParams.delete("token");
      window.history.replaceState(window.history.state, "", url.pathname + url.search + url.hash);
    }
  } catch (e) {
    /* an old browser: the token stays in the address bar */
  }

  /** A notice fixed on the page, made on first use and kept (its ``id``, ARIA ``role`` and CSS): this script's
   * connection banner, and static/controls.js's note under a number box (that script comes after this one). */
  function notice(id, role, css) {
    var el = document.getElementById(id);
    if (el === null && document.body) {
      el = document.createElement("div");
      el.id = id;
      el.setAttribute("role", role);
      el.style.cssText = css;
      document.body.appendChild(el);
    }
    return el;
  }
  window.fdsNotice = notice;

  var Native = window.Worker;
  if (typeof Native !== "function") return;

  var BANNER_CSS =
    "position:fixed;top:0;left:0;right:0;z-index:2147483647;padding:.6em 1em;" +
    "font:15px system-ui,sans-serif;background:#b3261e;color:#fff;text-align:center;" +
    "box-shadow:0 2px 6px rgba(0,0,0,.3)";
  var lostAt = 0;
  var pump = null;
  var everConnected = false;

  function show(text) {
    var banner = notice("fds-connection", "alert", BANNER_CSS);
    if (banner === null) return;
    banner.textContent = text;
    banner.style.display = "block";
  }

  function hide() {
    var banner = document.getElementById("fds-connection");
    if (banner !== null) banner.style.display = "none";
  }

  function message() {
    var s = Math.round((Date.now() - lostAt) / 1000);
    if (s < 60) {
      return "Lost the connection to the FDS Planner server: reconnecting\u2026 " +
        "Your scenario is kept in this browser and comes back when the server does.";
    }
    return "Still no FDS Planner server (" + Math.round(s / 60) + " min). Retrying every few seconds; " +
      "if it does not come back, ask for the address again (the server may have moved).";
  }

  function lost(worker) {
    if (lostAt === 0) lostAt = Date.now();
    if (everConnected) show(message());
    if (pump === null) {
      pump = window.setInterval(function () {
        if (everConnected) show(message());
        if (!document.hasFocus()) Native.prototype.postMessage.call(worker, { type: "retry" });
      }, 3000);
    }
  }

  function found() {
    everConnected = true;
    lostAt = 0;
    if (pump !== null) {
      window.clearInterval(pump);
      pump = null;
    }
    hide();
  }

  function Wrapped(scriptUrl, options) {
    var worker = new Native(scriptUrl, options);
    worker.addEventListener("message", function (event) {
      var d = event.data;
      if (!d || typeof d !== "object") return;
      if (d.type === "connected") found();
      else if (d.type === "closed") lost(worker);
    });
    return worker;
  }
  Wrapped.prototype = Native.prototype;
  window.Worker = Wrapped;
})();
