/* netrobot phone page: tap to talk, queue utterances, send them over the WebSocket.
 *
 * Protocol: docs/phones.md. Vanilla JS, no build step. Everything the phone must not lose
 * (its token and the utterances not yet acknowledged) lives in localStorage.
 *
 * URL parameters: ?code=<enrolment code>  ?speech=off (always use the text box)
 *                 ?spot=x,y (where the holder usually stands, sent at registration)
 */
(function () {
  "use strict";

  var params = new URLSearchParams(location.search);
  var KEY_DEVICE = "netrobot.device";      // {device_id, token, role, display_name, limits}
  var KEY_DEVICE_ID = "netrobot.device_id"; // the last device id typed (default of the form)
  var KEY_LANGUAGE = "netrobot.language";
  var MAX_BACKOFF_MS = 5000;
  var FIRST_BACKOFF_MS = 250;
  var PING_SILENCE_MS = 7000;   // the server pings every 2 s: silence this long = dead link
                                // (or 3.5 ping periods, if the server pings more slowly)
  var LOG_ITEMS = 100;
  var TALK_LIMIT_MS = 60000;    // a forgotten second tap ends the utterance after a minute

  var $ = function (id) { return document.getElementById(id); };
  var el = {
    status: $("status"), queued: $("queued"), error: $("error"), panel: $("register-panel"),
    summary: $("register-summary"), form: $("register-form"), deviceId: $("device-id"),
    role: $("role"), displayName: $("display-name"), code: $("code"), register: $("register"),
    talk: $("talk"), talkLabel: $("talk-label"), note: $("speech-note"), text: $("text"),
    language: $("language"), log: $("log")
  };

  function nowMs() { return performance.timeOrigin + performance.now(); }

  // ---- storage (falls back to memory where localStorage is blocked) --------------------
  var memory = {};
  function load(key, fallback) {
    var raw = null;
    try { raw = localStorage.getItem(key); } catch (e) { raw = memory[key] || null; }
    if (raw === null || raw === undefined) return fallback;
    try { return JSON.parse(raw); } catch (e) { return fallback; }
  }
  function save(key, value) {
    var raw = JSON.stringify(value);
    try { localStorage.setItem(key, raw); } catch (e) { memory[key] = raw; }
  }

  function uuid() {
    if (window.crypto && typeof crypto.randomUUID === "function") return crypto.randomUUID();
    // crypto.randomUUID needs a secure context; getRandomValues does not.
    var b = new Uint8Array(16);
    crypto.getRandomValues(b);
    b[6] = (b[6] & 0x0f) | 0x40;
    b[8] = (b[8] & 0x3f) | 0x80;
    var h = Array.prototype.map.call(b, function (x) { return (x + 0x100).toString(16).slice(1); });
    return h.slice(0, 4).join("") + "-" + h.slice(4, 6).join("") + "-" + h.slice(6, 8).join("") +
      "-" + h.slice(8, 10).join("") + "-" + h.slice(10).join("");
  }

  function randomDeviceId() {
    var b = new Uint8Array(2);
    crypto.getRandomValues(b);
    return "phone-" + ((b[0] << 8) | b[1]).toString(16).padStart(4, "0");
  }

  // ---- errors --------------------------------------------------------------------------
  var errorTimer = null;
  function showError(message) {
    el.error.textContent = message;
    el.error.hidden = false;
    clearTimeout(errorTimer);
    errorTimer = setTimeout(function () { el.error.hidden = true; }, 15000);
  }
  function clearError() { el.error.hidden = true; el.error.textContent = ""; }

  // ---- device and queue ----------------------------------------------------------------
  var device = load(KEY_DEVICE, null);
  function queueKey() { return "netrobot.queue." + (device ? device.device_id : "-"); }
  var queue = device ? load(queueKey(), []) : [];

  function saveQueue() { save(queueKey(), queue); renderQueued(); }
  function renderQueued() { el.queued.textContent = String(queue.length); }

  // ---- the log of sent utterances -------------------------------------------------------
  function logItem(id) {
    return el.log.querySelector('li[data-id="' + CSS.escape(id) + '"]');
  }
  function logAdd(u) {
    if (logItem(u.id)) return;
    var li = document.createElement("li");
    li.dataset.id = u.id;
    li.dataset.state = "queued";
    var time = document.createElement("time");
    time.textContent = new Date(u.tap_start_ms).toLocaleTimeString();
    var text = document.createElement("span");
    text.className = "said";
    text.textContent = u.text;
    var state = document.createElement("span");
    state.className = "state";
    li.append(time, text, state);
    el.log.prepend(li);
    while (el.log.children.length > LOG_ITEMS) el.log.lastElementChild.remove();
    logState(u.id, "queued");
  }
  function logState(id, state, detail) {
    var li = logItem(id);
    if (!li) return;
    li.dataset.state = state;
    li.querySelector(".state").textContent = detail ? state + ": " + detail : state;
  }

  // ---- connection ----------------------------------------------------------------------
  var ws = null;
  var attempt = 0;
  var reconnectTimer = null;
  var watchdog = null;
  var lastPing = 0;             // when the last ping arrived (phone ms)
  var pingPeriod = 2000;        // the server's ping period, as observed
  var inflight = {};            // ids sent on the current socket and not yet answered
  var pumpTimer = null;
  var bucket = { tokens: 0, at: 0 };

  function setStatus(state) {
    el.status.dataset.state = state;
    el.status.textContent = state;
  }

  function wsUrl() {
    var scheme = location.protocol === "https:" ? "wss:" : "ws:";
    return scheme + "//" + location.host + "/api/ws?token=" + encodeURIComponent(device.token);
  }

  function connect() {
    clearTimeout(reconnectTimer);
    reconnectTimer = null;
    if (!device || !device.token) { setStatus("offline"); return; }
    if (ws && (ws.readyState === WebSocket.CONNECTING || ws.readyState === WebSocket.OPEN)) return;
    setStatus("connecting");
    var sock;
    try { sock = new WebSocket(wsUrl()); } catch (e) { scheduleReconnect(); return; }
    ws = sock;
    inflight = {};
    lastPing = 0;
    sock.onopen = function () {
      if (ws !== sock) return;
      attempt = 0;
      setStatus("online");
      clearError();
      bucket = { tokens: burst(), at: nowMs() };
      feedWatchdog(sock);
      pump();               // resend the whole queue, in order
    };
    sock.onmessage = function (event) {
      var t1 = nowMs();
      if (ws !== sock) return;
      feedWatchdog(sock);
      var msg;
      try { msg = JSON.parse(event.data); } catch (e) { return; }
      if (!msg || typeof msg !== "object") return;
      if (msg.type === "ping") {
        if (lastPing) pingPeriod = Math.min(60000, t1 - lastPing);
        lastPing = t1;
        sock.send(JSON.stringify({ type: "pong", id: msg.id, t0: msg.t0, t1: t1, t2: nowMs() }));
      } else if (msg.type === "ack") {
        onAck(msg);
      } else if (msg.type === "error") {
        onServerError(msg);
      }
    };
    sock.onclose = function (event) {
      if (ws !== sock) return;
      ws = null;
      clearTimeout(watchdog);
      inflight = {};
      setStatus("offline");
      if (event.code === 4401 || event.code === 4403) {
        showError("This phone's registration is no longer valid: please register again.");
        forgetToken();
        return;
      }
      if (event.code === 4409) {
        // This phone connected again elsewhere (another tab): that connection has the slot.
        showError("This phone is connected in another tab or window: reload here to use it.");
        return;
      }
      if (event.code === 4429) showError("Too many messages: the server closed the link.");
      scheduleReconnect();
    };
    sock.onerror = function () { /* onclose follows */ };
  }

  function feedWatchdog(sock) {
    clearTimeout(watchdog);
    watchdog = setTimeout(function () {
      // No ping for too long: the link is dead even if the socket does not know it yet.
      if (ws === sock) { try { sock.close(4000, "no ping"); } catch (e) { /* closed */ } drop(sock); }
    }, Math.max(PING_SILENCE_MS, 3.5 * pingPeriod));
  }

  function drop(sock) {
    if (ws !== sock) return;
    ws = null;
    inflight = {};
    setStatus("offline");
    scheduleReconnect();
  }

  function scheduleReconnect() {
    if (reconnectTimer || !device || !device.token) return;
    var delay = Math.min(MAX_BACKOFF_MS, FIRST_BACKOFF_MS * Math.pow(2, attempt));
    attempt += 1;
    delay = delay * (0.8 + 0.4 * Math.random());
    reconnectTimer = setTimeout(connect, Math.min(MAX_BACKOFF_MS, delay));
  }

  function forgetToken() {
    if (!device) return;
    device.token = null;
    save(KEY_DEVICE, device);
    el.panel.open = true;
    updateTalk();
  }

  // Client-side pacing below the server's limit (rate_per_s, burst 2x) so a long queue
  // resent after a reconnect is not rejected as a flood.
  function rate() { return (device && device.limits && device.limits.rate_per_s) || 20; }
  function burst() { return Math.max(1, Math.floor(rate())); }
  function takeToken() {
    var t = nowMs();
    bucket.tokens = Math.min(burst(), bucket.tokens + (t - bucket.at) * rate() * 0.5 / 1000);
    bucket.at = t;
    if (bucket.tokens < 1) return false;
    bucket.tokens -= 1;
    return true;
  }

  function pump() {
    clearTimeout(pumpTimer);
    pumpTimer = null;
    if (!ws || ws.readyState !== WebSocket.OPEN) return;
    for (var i = 0; i < queue.length; i++) {
      var u = queue[i];
      if (inflight[u.id]) continue;
      if (!takeToken()) { pumpTimer = setTimeout(pump, 1000 / rate()); return; }
      inflight[u.id] = true;
      ws.send(JSON.stringify(wire(u)));
      logState(u.id, "queued", "sent");
    }
  }

  function wire(u) {
    return {
      type: "utterance", id: u.id, tap_start_ms: u.tap_start_ms, tap_end_ms: u.tap_end_ms,
      text: u.text, confidence: u.confidence, alternatives: u.alternatives, language: u.language
    };
  }

  function removeFromQueue(id) {
    var before = queue.length;
    queue = queue.filter(function (u) { return u.id !== id; });
    if (queue.length !== before) saveQueue();
    delete inflight[id];
  }

  function onAck(msg) {
    removeFromQueue(msg.id);
    logState(msg.id, "acked", msg.duplicate ? "already received" : "");
  }

  // Rejections that resending cannot fix: the utterance leaves the queue, marked failed.
  var PERMANENT = { malformed: true, too_large: true, forbidden: true, unsupported: true,
                    implausible_time: true };

  function onServerError(msg) {
    var text = (msg.reason || "error") + (msg.message ? ": " + msg.message : "");
    showError("Server: " + text);
    if (msg.id === null || msg.id === undefined) return;
    if (PERMANENT[msg.reason]) {
      removeFromQueue(msg.id);
      logState(msg.id, "failed", msg.reason);
    } else {
      // rate_limited (or anything transient): keep it queued and try again shortly.
      delete inflight[msg.id];
      clearTimeout(pumpTimer);
      pumpTimer = setTimeout(pump, 1000);
    }
  }

  var MAX_TEXT_CHARS = 2000;   // the server's limit on text and on each alternative

  function enqueue(u) {
    if (u.text.length > MAX_TEXT_CHARS) {
      showError("Too long: at most " + MAX_TEXT_CHARS + " characters.");
      return;
    }
    var size = new Blob([JSON.stringify(wire(u))]).size;
    var limit = (device && device.limits && device.limits.max_message_bytes) || 16384;
    if (size > limit) {
      showError("Too long to send (" + size + " bytes, the limit is " + limit + ").");
      return;
    }
    queue.push(u);
    saveQueue();
    logAdd(u);
    pump();
  }

  window.addEventListener("online", function () { attempt = 0; connect(); });
  window.addEventListener("offline", function () {
    // The phone lost its network: stop trusting the socket, queue until it is back.
    if (ws) { var s = ws; try { s.close(4000, "offline"); } catch (e) { /* closed */ } drop(s); }
  });
  document.addEventListener("visibilitychange", function () {
    if (document.visibilityState === "visible" && !ws) { attempt = 0; connect(); }
  });
  window.addEventListener("storage", function (event) {
    // Another tab of this page changed the queue: follow it.
    if (event.key === queueKey()) {
      queue = load(queueKey(), []);
      renderQueued();
      queue.forEach(logAdd);
    }
  });

  // ---- registration --------------------------------------------------------------------
  function parseSpot(raw) {
    if (!raw) return null;
    var parts = raw.split(",").map(Number);
    if (parts.length !== 2 || !parts.every(isFinite)) return null;
    return parts;
  }

  el.form.addEventListener("submit", function (event) {
    event.preventDefault();
    clearError();
    var id = el.deviceId.value.trim();
    if (!/^[A-Za-z0-9_.-]{1,64}$/.test(id)) {
      showError("Device id: 1-64 letters, digits, '_', '.' or '-'.");
      return;
    }
    if (!el.code.value.trim()) {
      showError("No enrolment code: open the link from the shop's QR code.");
      return;
    }
    save(KEY_DEVICE_ID, id);
    el.register.disabled = true;
    var body = {
      device_id: id, role: el.role.value, display_name: el.displayName.value.trim() || null,
      code: el.code.value.trim(), spot: parseSpot(params.get("spot"))
    };
    fetch("/api/register", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body)
    }).then(function (resp) {
      return resp.text().then(function (raw) {
        var data = null;
        try { data = JSON.parse(raw); } catch (e) { data = null; }
        if (!resp.ok || !data || !data.token) {
          var why = data && data.reason
            ? data.reason + (data.message ? ": " + data.message : "") : raw;
          throw new Error("Registration failed (" + resp.status + "): " + (why || resp.statusText));
        }
        return data;
      });
    }).then(function (data) {
      var sameDevice = device && device.device_id === data.device_id;
      if (ws) { var s = ws; ws = null; try { s.close(1000, "re-registered"); } catch (e) { /* */ } }
      device = {
        device_id: data.device_id, token: data.token, role: body.role,
        display_name: body.display_name || "", limits: data.limits || {}
      };
      save(KEY_DEVICE, device);
      if (!sameDevice) {
        queue = load(queueKey(), []);
        el.log.textContent = "";
        queue.forEach(logAdd);
      }
      renderQueued();
      el.panel.open = false;
      updateTalk();
      attempt = 0;
      connect();
    }).catch(function (err) {
      showError(err && err.message ? err.message : "Registration failed: " + err);
    }).finally(function () {
      el.register.disabled = false;
    });
  });

  // ---- speech recognition --------------------------------------------------------------
  var Recognition = window.SpeechRecognition || window.webkitSpeechRecognition || null;
  var speechOff = params.get("speech") === "off";
  var speechBroken = null;      // why speech recognition failed for this page, if it did

  function speechUsable() { return !!Recognition && !speechOff && !speechBroken; }

  function describeSpeech() {
    if (speechOff) el.note.textContent = "Speech recognition off: type what you say.";
    else if (!Recognition) el.note.textContent =
      "This browser has no speech recognition: type what you say, then tap again.";
    else if (speechBroken) el.note.textContent =
      "Speech recognition unavailable (" + speechBroken + "): type what you say, then tap again.";
    else el.note.textContent = "Tap, speak, tap again. You can correct the text before the second tap.";
    document.body.classList.toggle("typing", !speechUsable());
  }

  // ---- tap to talk ---------------------------------------------------------------------
  var talk = null;   // the utterance being spoken: {tap_start_ms, recognition, heard, ...}

  function updateTalk() {
    var registered = !!(device && device.token);
    el.talk.disabled = !registered;
    var active = !!talk;
    el.talk.dataset.state = active ? "recording" : "idle";
    el.talk.setAttribute("aria-pressed", active ? "true" : "false");
    el.talkLabel.textContent = !registered ? "Register first" : active ? "Tap to send" : "Tap to talk";
    el.summary.textContent = registered
      ? "Registered as " + device.device_id + " (" + (device.role || "customer") + ") · change"
      : "Register this phone";
  }

  function startTalk() {
    clearError();
    talk = { tap_start_ms: nowMs(), recognition: null, heard: null, ended: null, limit: null };
    talk.limit = setTimeout(function () { if (talk) stopTalk(); }, TALK_LIMIT_MS);
    if (speechUsable()) startRecognition(talk);
    if (!talk.recognition) el.text.focus();
    updateTalk();
  }

  function startRecognition(t) {
    t.heard = { prior: [], finals: [], interim: "" };
    t.ended = new Promise(function (resolve) { t.resolveEnded = resolve; });
    t.stopping = false;
    t.shown = "";
    el.text.value = "";
    if (!listen(t)) { t.heard = null; t.recognition = null; }
  }

  // One recognition session; the browser may end it on its own (silence), and while the
  // tap lasts a new one continues it.
  function listen(t) {
    var rec;
    try {
      rec = new Recognition();
      rec.lang = el.language.value;
      rec.continuous = true;
      rec.interimResults = true;
      rec.maxAlternatives = 3;
    } catch (e) {
      speechFailed(String((e && e.name) || e));
      return false;
    }
    var session = [];
    rec.onresult = function (event) {
      var interim = "";
      session = [];
      for (var i = 0; i < event.results.length; i++) {
        var r = event.results[i];
        if (r.isFinal) {
          var alts = [];
          for (var j = 0; j < r.length; j++) {
            alts.push({ text: r[j].transcript, confidence: r[j].confidence });
          }
          session.push(alts);
        } else if (r.length) {
          interim += r[0].transcript;
        }
      }
      t.heard.finals = t.heard.prior.concat(session);
      t.heard.interim = interim;
      if (el.text.value === t.shown) {   // the user has not started correcting it
        el.text.value = heardText(t.heard, true);
        t.shown = el.text.value;
      }
    };
    rec.onerror = function (event) {
      var code = event.error || "error";
      if (code === "no-speech" || code === "aborted") return;
      t.failed = true;
      speechFailed(code);   // not-allowed, service-not-allowed, network, audio-capture, ...
    };
    rec.onend = function () {
      t.heard.prior = t.heard.prior.concat(session);
      session = [];
      if (talk === t && !t.stopping && !t.failed && speechUsable()) {
        if (listen(t)) return;
      }
      t.recognition = t.recognition === rec ? null : t.recognition;
      if (t.resolveEnded) t.resolveEnded();
    };
    try {
      rec.start();
    } catch (e) {
      speechFailed(String((e && e.name) || e));
      return false;
    }
    t.recognition = rec;
    return true;
  }

  function speechFailed(reason) {
    speechBroken = reason;
    describeSpeech();
    showError("Speech recognition failed (" + reason + "): type what you said, then tap again.");
    if (talk) el.text.focus();
  }

  function clean(s) { return String(s || "").replace(/\s+/g, " ").trim(); }

  function heardText(heard, withInterim) {
    var best = heard.finals.map(function (alts) { return alts[0].text; }).join(" ");
    return clean(withInterim ? best + " " + heard.interim : best);
  }

  function heardDetails(heard) {
    var confs = heard.finals.map(function (alts) { return alts[0].confidence; })
      .filter(function (c) { return typeof c === "number" && isFinite(c) && c > 0; });
    var confidence = confs.length ? confs.reduce(function (a, b) { return a + b; }, 0) / confs.length : 0.5;
    var alternatives = [];
    for (var k = 1; k < 3; k++) {
      // k-th alternative of each segment where it has one, the best one elsewhere
      var alt = clean(heard.finals.map(function (alts) { return (alts[k] || alts[0]).text; }).join(" "));
      if (alt && alt !== heardText(heard, false) && alternatives.indexOf(alt) < 0) alternatives.push(alt);
    }
    return { confidence: Math.min(1, Math.max(0, confidence)), alternatives: alternatives };
  }

  function stopTalk() {
    var t = talk;
    talk = null;
    clearTimeout(t.limit);
    var tapEnd = nowMs();
    updateTalk();
    var finish = function () {
      if (t.heard && t.heard.finals.length === 0 && t.heard.interim && el.text.value === t.shown) {
        el.text.value = clean(t.heard.interim);   // only an interim guess was heard
        t.shown = el.text.value;
      }
      var typed = clean(el.text.value);
      if (!typed) {
        showError("Nothing to send: no speech recognised and the text box is empty.");
        return;
      }
      var u = {
        id: uuid(), tap_start_ms: t.tap_start_ms, tap_end_ms: tapEnd, text: typed,
        confidence: 1.0, alternatives: [], language: el.language.value
      };
      if (t.heard && t.heard.finals.length && typed === heardText(t.heard, false)) {
        var d = heardDetails(t.heard);   // the recogniser's own words, not edited
        u.confidence = d.confidence;
        u.alternatives = d.alternatives;
      } else if (t.heard && typed === clean(t.shown) && t.heard.interim) {
        u.confidence = 0.5;
      }
      el.text.value = "";
      enqueue(u);
    };
    if (t.recognition) {
      t.stopping = true;
      var rec = t.recognition;
      try { rec.stop(); } catch (e) { /* already ended */ }
      // Final results arrive after stop(); wait for the end, at most 3 s.
      Promise.race([t.ended, new Promise(function (r) { setTimeout(r, 3000); })]).then(function () {
        try { rec.abort(); } catch (e) { /* ended */ }
        finish();
      });
    } else {
      finish();
    }
  }

  el.talk.addEventListener("click", function () {
    if (!device || !device.token) { showError("Register this phone first."); return; }
    if (talk) stopTalk(); else startTalk();
  });

  // ---- start ---------------------------------------------------------------------------
  function init() {
    el.deviceId.value = (device && device.device_id) || load(KEY_DEVICE_ID, null) || randomDeviceId();
    if (!load(KEY_DEVICE_ID, null)) save(KEY_DEVICE_ID, el.deviceId.value);
    if (device) {
      el.role.value = device.role || "customer";
      el.displayName.value = device.display_name || "";
    }
    if (params.get("role") === "shopkeeper" || params.get("role") === "customer") {
      el.role.value = params.get("role");
    }
    el.code.value = params.get("code") || "";
    var lang = load(KEY_LANGUAGE, null) || navigator.language;
    var options = Array.prototype.map.call(el.language.options, function (o) { return o.value; });
    if (options.indexOf(lang) < 0) {
      lang = options.find(function (o) { return lang && o.slice(0, 2) === lang.slice(0, 2); }) || "en-US";
    }
    el.language.value = lang;
    el.language.addEventListener("change", function () { save(KEY_LANGUAGE, el.language.value); });
    el.panel.open = !(device && device.token);
    describeSpeech();
    queue.forEach(logAdd);
    renderQueued();
    updateTalk();
    setStatus("offline");
    connect();
  }

  init();
})();
