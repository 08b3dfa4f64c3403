/* FDS Planner, in viser's page (put there by app/classroom.py beside static/classroom.js).
 *
 * It comes after static/classroom.js, whose window.fdsNotice makes the note.
 *
 * 1. Every number box honest.  viser's client sends a number box's value only when its text is a finite
 *    number: an emptied box, "-", "." (letters never get in) are not sent, so the box would stay blank while
 *    the old value stays in force.  When such a box loses focus or takes Enter, its text goes back to the
 *    value in force (the slider beside it holds that value; a box without a slider gets the last number it
 *    showed), and a note under it says so, naming the allowed range.  Going back goes through the box's own
 *    input handling, so viser's client sends the value in force again, which the server ignores (it has it).
 * 2. Delete or Backspace removes the selected obstacle (Draw's Selected menu), by pressing Draw's own
 *    "Delete selected" button, so the server does exactly what that button does (undoable, re-planned).
 *    Never while a box that takes typing has the focus (a number box, a text box, a menu being searched);
 *    in a menu's box that is closed, with the caret at its end (the Selected menu just used), Delete would
 *    change nothing, so there it deletes the obstacle (Backspace still edits the box).
 */
(function () {
  "use strict";

  var BOX = "mantine-NumberInput-input";
  var DELETE_LABEL = "Delete selected";
  var lastNumber = new WeakMap();
  var note = null;
  var noteTimer = null;
  var NOTE_CSS =
    "position:fixed;z-index:2147483646;max-width:22em;padding:.35em .6em;border-radius:4px;" +
    "font:12px system-ui,sans-serif;background:#fff3cd;color:#3d2c00;border:1px solid #d6b656;" +
    "box-shadow:0 1px 4px rgba(0,0,0,.25);pointer-events:none";
  var nativeValue = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value");

  function isBox(el) {
    return !!el && el.tagName === "INPUT" && el.classList.contains(BOX);
  }

  function isNumber(text) {
    return String(text).trim() !== "" && isFinite(Number(text));
  }

  /** The nearest element around ``el`` (at most a few levels up) that holds a match for ``selector``. */
  function near(el, selector) {
    for (var up = el.parentElement, k = 0; up && k < 8; up = up.parentElement, k++) {
      var found = up.querySelector(selector);
      if (found) return found;
    }
    return null;
  }

  function label(box) {
    var l = near(box, "label");
    return l ? l.textContent.trim() : "This box";
  }

  function show(box, text) {
    note = window.fdsNotice ? window.fdsNotice("fds-box-note", "status", NOTE_CSS) : null;
    if (note === null) return;
    var r = box.getBoundingClientRect();
    note.textContent = text;
    note.style.display = "block";
    note.style.top = Math.round(r.bottom + 4) + "px";
    note.style.left = Math.max(4, Math.round(r.right - 280)) + "px";
    if (noteTimer !== null) window.clearTimeout(noteTimer);
    noteTimer = window.setTimeout(function () {
      note.style.display = "none";
      noteTimer = null;
    }, 6000);
  }

  /** The value in force for ``box`` and its allowed range, as text ({value, range}); value null if unknown. */
  function inForce(box) {
    var thumb = near(box, '[role="slider"]');
    if (thumb !== null && isNumber(thumb.getAttribute("aria-valuenow"))) {
      var lo = thumb.getAttribute("aria-valuemin");
      var hi = thumb.getAttribute("aria-valuemax");
      var range = isNumber(lo) && isNumber(hi) ? " (allowed " + Number(lo) + " \u2026 " + Number(hi) + ")" : "";
      return { value: String(Number(thumb.getAttribute("aria-valuenow"))), range: range };
    }
    var last = lastNumber.get(box);
    return { value: last === undefined ? null : last, range: "" };
  }

  function restore(box) {
    var text = box.value;
    if (isNumber(text)) return;
    var now = inForce(box);
    if (now.value === null) return;
    nativeValue.set.call(box, now.value);
    box.dispatchEvent(new Event("input", { bubbles: true }));
    var said = text.trim() === "" ? "An empty box" : "\u201c" + text + "\u201d";
    show(box, label(box) + ": " + said + " is not a number: " + now.value + " is in force" + now.range + ".");
  }

  function remember(event) {
    var box = event.target;
    if (isBox(box) && isNumber(box.value)) lastNumber.set(box, box.value);
  }

  document.addEventListener("focusin", remember, true);
  document.addEventListener("input", remember, true);
  document.addEventListener(
    "focusout",
    function (event) {
      if (isBox(event.target)) restore(event.target);
    },
    true
  );

  function takesTyping(el) {
    if (!el || el === document.body) return false;
    if (el.isContentEditable) return true;
    var tag = el.tagName;
    if (tag === "TEXTAREA" || tag === "SELECT") return true;
    if (tag !== "INPUT") return false;
    return !el.readOnly && !/^(checkbox|radio|button|submit|range)$/i.test(el.type);
  }

  /** A menu's box, closed, its caret at the end: Delete would change nothing there (the menu just used). */
  function idleMenu(el, key) {
    return (
      key === "Delete" &&
      !!el &&
      el.tagName === "INPUT" &&
      el.classList.contains("mantine-Select-input") &&
      el.getAttribute("aria-expanded") !== "true" &&
      el.selectionStart === el.value.length &&
      el.selectionEnd === el.value.length
    );
  }

  function deleteButton() {
    var buttons = document.querySelectorAll("button");
    for (var i = 0; i < buttons.length; i++) {
      if (buttons[i].textContent.trim() === DELETE_LABEL && !buttons[i].disabled) return buttons[i];
    }
    return null;
  }

  document.addEventListener(
    "keydown",
    function (event) {
      if (event.key === "Enter" && isBox(event.target)) {
        restore(event.target);
        return;
      }
      if (event.key !== "Delete" && event.key !== "Backspace") return;
      if (event.repeat || event.ctrlKey || event.metaKey || event.altKey) return;
      if (takesTyping(event.target) && !idleMenu(event.target, event.key)) return;
      var button = deleteButton();
      if (button === null) return;
      event.preventDefault();
      button.click();
    },
    true
  );
})();
