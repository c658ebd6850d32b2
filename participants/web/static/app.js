// The participant's page: screens arrive as server-sent events; answers and continue buttons go
// back as JSON posts. The response time is the browser's: from the frame after the view and the
// question are painted (requestAnimationFrame twice, after the image has loaded) to the click or
// key (performance.now()). Every request carries the tab's id (one tab holds the page) and, where
// the server has one, its token.
"use strict";
(() => {
  const query = new URLSearchParams(location.search);
  const token = query.get("token") || "";
  const $ = (id) => document.getElementById(id);
  const MESSAGES = {
    waiting: ["Please wait", "The study is getting ready. The first page appears here by itself."],
    refused: ["This study is already open in another tab",
      "Please go back to the tab or window where the study is open. If you closed it, reload this page."],
    superseded: ["This page was opened again",
      "The study goes on in the tab or window opened last. You may close this one."],
  };
  const tab = tabId();
  let current = null; // the screen shown now
  let shownAt = null; // performance.now() once its view and question were painted
  let busy = false; // an answer or a continue is on its way
  let source = null;

  function tabId() {
    let id = sessionStorage.getItem("leapt-tab");
    if (!id) {
      const bytes = new Uint8Array(16);
      crypto.getRandomValues(bytes);
      id = Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
      sessionStorage.setItem("leapt-tab", id); // kept by a reload of this tab, not by a new tab
    }
    return id;
  }

  function withToken(path) {
    return token ? `${path}${path.includes("?") ? "&" : "?"}token=${encodeURIComponent(token)}` : path;
  }

  async function post(path, body) {
    const headers = { "Content-Type": "application/json" };
    if (token) headers["X-Leapt-Token"] = token;
    const r = await fetch(withToken(path), { method: "POST", headers, body: JSON.stringify({ tab, ...body }) });
    let data = {};
    try { data = await r.json(); } catch (e) { data = {}; }
    return { ok: r.ok, code: r.status, data };
  }

  const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

  function connect() {
    source = new EventSource(withToken(`/api/events?tab=${tab}`));
    source.onmessage = (e) => { $("connection").textContent = ""; render(JSON.parse(e.data)); };
    source.onerror = () => {
      if (source.readyState !== EventSource.CLOSED) {
        $("connection").textContent = "Connection to the study lost - reconnecting...";
      }
    };
  }

  function render(s) {
    if (s.page === "refused" || s.page === "superseded") source.close();
    if (current && s.id === current.id) { // the same screen again: a reconnection, or now saved
      if (s.saved && current.page === "question") { busy = true; saved(null); }
      return;
    }
    current = s;
    shownAt = null;
    busy = false;
    document.body.dataset.page = s.page;
    document.body.dataset.screen = s.id; // for tests and screenshots
    $("progress").textContent = s.progress || "";
    if (s.page === "question") question(s); else message(s);
  }

  function outcome(list, lines) {
    list.replaceChildren(...(lines || []).map((line) => {
      const li = document.createElement("li");
      li.textContent = line;
      return li;
    }));
  }

  function message(s) {
    $("question-page").hidden = true;
    $("message-page").hidden = false;
    const [title, text] = MESSAGES[s.page] || [s.title, s.text];
    $("msg-title").textContent = title || "";
    $("msg-text").textContent = text || "";
    $("msg-status").textContent = "";
    outcome($("msg-outcome"), s.outcome);
    const button = $("continue");
    button.hidden = !s.gate;
    button.textContent = s.button || "Continue";
    button.disabled = s.page === "consent";
    $("consent-box").hidden = s.page !== "consent";
    $("consent").checked = false;
    $("msg-title").focus({ preventScroll: true });
  }

  async function proceed() {
    if (!current || !current.gate || busy) return;
    busy = true;
    $("continue").disabled = true;
    $("msg-status").textContent = "Please wait...";
    const gate = current.gate;
    try {
      const r = await post("/api/continue", { gate, consent: $("consent").checked });
      if (!r.ok && r.data.status !== "stale") throw new Error(r.data.status || r.code);
    } catch (e) {
      if (current && current.gate === gate) {
        busy = false;
        $("continue").disabled = current.page === "consent" && !$("consent").checked;
        $("msg-status").textContent = "That did not reach the study - please press the button again.";
      }
    }
  }

  function question(s) {
    $("message-page").hidden = true;
    $("question-page").hidden = false;
    $("practice").hidden = !s.practice;
    outcome($("q-outcome"), s.outcome);
    $("question").textContent = s.question;
    $("q-status").textContent = "";
    const box = $("options");
    box.replaceChildren(...s.options.map((o) => {
      const b = document.createElement("button");
      b.type = "button";
      b.className = "option";
      b.disabled = true;
      b.dataset.key = o.key;
      b.setAttribute("aria-keyshortcuts", o.key);
      b.setAttribute("aria-pressed", "false");
      const k = document.createElement("kbd");
      k.textContent = o.key;
      const label = document.createElement("span");
      label.textContent = o.label;
      b.append(k, label);
      // a click from the keyboard (Enter or Space on the focused button) has detail 0
      b.addEventListener("click", (e) => choose(o, e.detail === 0 ? "key" : "click"));
      return b;
    }));
    const id = s.id;
    const painted = () => requestAnimationFrame(() => requestAnimationFrame(() => {
      if (!current || current.id !== id || busy) return;
      shownAt = performance.now();
      for (const b of box.querySelectorAll("button")) b.disabled = false;
      document.body.dataset.ready = id; // for tests and screenshots: the answer clock runs
    }));
    const img = new Image(384, 384);
    img.id = "view";
    img.alt = s.image_alt || "";
    if (s.image) {
      img.addEventListener("load", painted, { once: true });
      img.addEventListener("error", painted, { once: true });
      img.src = s.image;
    }
    $("view").replaceWith(img);
    if (s.saved) { // answered already (this page was reloaded): nothing to answer again
      busy = true;
      saved(null);
    }
    if (!s.image) painted();
    $("question").focus({ preventScroll: true });
  }

  function saved(label) {
    const which = label ? `: ${label}` : "";
    $("q-status").textContent = `\u2714\uFE0E Saved${which}. The robot acts now - the next page comes by itself.`;
  }

  async function choose(o, via) {
    if (!current || current.page !== "question" || shownAt === null || busy) return;
    busy = true;
    const rt = (performance.now() - shownAt) / 1000;
    for (const b of $("options").querySelectorAll("button")) {
      b.disabled = true;
      b.setAttribute("aria-pressed", String(b.dataset.key === o.key));
    }
    $("q-status").textContent = `Saving your answer: ${o.label}...`;
    const sent = current.id;
    const body = { step_id: current.step_id, key: o.key, via, client_rt: rt };
    for (let attempt = 0; attempt < 30; attempt += 1) { // the server takes each step's answer once
      try {
        const r = await post("/api/answer", body);
        if (r.ok && r.data.status === "saved") { if (current && current.id === sent) saved(o.label); return; }
        if (r.code === 202) continue;
        if (r.data.status === "stale" || r.data.status === "not_yours") return; // a newer screen comes
        throw new Error(r.data.status || r.code);
      } catch (e) {
        if (current && current.id === sent) $("q-status").textContent = "Saving is taking long - trying again...";
        await sleep(1000);
      }
    }
  }

  document.addEventListener("keydown", (e) => {
    if (e.ctrlKey || e.metaKey || e.altKey || e.repeat || !current || current.page !== "question") return;
    const o = current.options.find((x) => x.key === e.key) || current.options.find((x) => x.key === e.key.toLowerCase());
    if (o) {
      e.preventDefault();
      choose(o, "key");
    } else if (e.key.length === 1 && e.key !== " " && shownAt !== null && !busy) {
      $("q-status").textContent = `"${e.key}" is not an answer here: press one of ${current.options.map((x) => x.key).join(", ")}.`;
    }
  });
  $("continue").addEventListener("click", proceed);
  $("consent").addEventListener("change", () => { $("continue").disabled = !$("consent").checked || busy; });
  connect();
})();
