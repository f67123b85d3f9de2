// The participant's page logic. Everything goes through the JSON API (docs/participant_api.md);
// events and answers are queued in localStorage and retried until the server acknowledges them.
(function () {
  "use strict";
  const main = document.getElementById("main");
  const API = main.dataset.api, CSRF = main.dataset.csrf, TOKEN = main.dataset.token;
  const QKEY = "b2f-queue-" + TOKEN;
  const $ = (id) => document.getElementById(id);

  function uid() {
    const a = new Uint8Array(12);
    crypto.getRandomValues(a);
    return Array.from(a, (b) => b.toString(16).padStart(2, "0")).join("");
  }

  async function post(path, body) {
    const r = await fetch(API + "/" + path, {
      method: "POST", credentials: "same-origin",
      headers: { "Content-Type": "application/json", "X-CSRF-Token": CSRF },
      body: JSON.stringify(body || {}),
    });
    let j = null;
    try { j = await r.json(); } catch (e) { j = null; }
    return { status: r.status, body: j };
  }

  // ---- the durable queue -------------------------------------------------------------------
  function loadQ() { try { return JSON.parse(localStorage.getItem(QKEY) || "[]"); } catch (e) { return []; } }
  function saveQ(q) { localStorage.setItem(QKEY, JSON.stringify(q)); }
  function enqueue(path, body) { const q = loadQ(); q.push({ path, body }); saveQ(q); flush(); }
  let flushing = null;
  function flush() {
    if (flushing) return flushing;
    flushing = (async () => {
      let delay = 400;
      for (;;) {
        const q = loadQ();
        if (!q.length) break;
        const item = q[0];
        let res = null;
        try { res = await post(item.path, item.body); } catch (e) { res = null; }
        if (res && res.status < 500 && res.status !== 429) {
          if (res.status >= 400) console.warn("refused", item, res.body);
          saveQ(loadQ().filter((x) => x.body.key !== item.body.key));
          if ($("offline")) $("offline").hidden = true;
          delay = 400;
        } else {
          if ($("offline")) $("offline").hidden = false;
          await new Promise((r) => setTimeout(r, delay));
          delay = Math.min(delay * 2, 5000);
        }
      }
      flushing = null;
    })();
    return flushing;
  }
  function event(trial, type, data) { enqueue("events", { trial, type, key: uid(), data: data || {} }); }
  async function postRetry(path, body) {
    for (let delay = 400; ; delay = Math.min(delay * 2, 5000)) {
      try {
        const res = await post(path, body);
        if (res.status < 500) return res;
      } catch (e) { /* offline: retry */ }
      if ($("offline")) $("offline").hidden = false;
      await new Promise((r) => setTimeout(r, delay));
    }
  }
  async function getState() {
    for (let delay = 400; ; delay = Math.min(delay * 2, 5000)) {
      try { const r = await fetch(API + "/state", { credentials: "same-origin" }); if (r.ok) return r.json(); } catch (e) { /* retry */ }
      await new Promise((r) => setTimeout(r, delay));
    }
  }
  window.addEventListener("online", () => flush());
  window.addEventListener("blur", () => event(currentTrial, "blur"));
  window.addEventListener("focus", () => event(currentTrial, "focus"));
  document.addEventListener("visibilitychange", () => event(currentTrial, document.hidden ? "blur" : "focus", { visibility: document.visibilityState }));
  let currentTrial = 0;

  // ---- one trial: preload, play without seeking, unlock after a full viewing -----------------
  function runTrial(spec, trial, onDone) {
    currentTrial = trial;
    const video = $("video"), play = $("play"), replay = $("replay"), form = $("questions");
    const sets = Array.from(form.querySelectorAll("fieldset.question"));
    const bin = 0.1, nbins = Math.max(1, Math.ceil(spec.duration_s / bin));
    let covered = new Array(nbins).fill(false), lastT = 0, lastWall = 0, playStart = 0, unlockedAt = null, plays = 0;
    const rt = {};
    form.reset();
    sets.forEach((f) => { f.disabled = true; });
    $("next").disabled = true;
    form.setAttribute("aria-disabled", "true");
    play.disabled = true; play.hidden = false; replay.hidden = true;
    $("loading").hidden = false; $("load-progress").value = 0;
    video.width = spec.width; video.height = spec.height;
    if (spec.poster) video.poster = spec.poster;
    video.src = spec.video;
    video.load();
    const ready = () => { play.disabled = false; $("load-progress").value = 100; $("loading").hidden = true; };
    video.onprogress = () => {
      if (video.duration && video.buffered.length) {
        const end = video.buffered.end(video.buffered.length - 1);
        $("load-progress").value = Math.round(100 * end / video.duration);
        if (end >= video.duration - 0.05) ready();
      }
    };
    video.oncanplaythrough = ready;
    video.onwaiting = () => { if (plays) event(trial, "stall", { t: video.currentTime }); };
    video.onerror = () => {  // e.g. offline: log it and load again until it works
      event(trial, "error", { code: video.error ? video.error.code : 0 });
      if (!plays) setTimeout(() => { if (currentTrial === trial && !plays) { video.src = spec.video; video.load(); } }, 1500);
    };
    video.onseeking = () => {
      if (Math.abs(video.currentTime - lastT) > 0.3 && !video.ended) video.currentTime = lastT;
    };
    video.ontimeupdate = () => {
      // Only progress that real playback can explain counts as viewed: a jump forward (a seek,
      // even one the seeking handler has not undone yet) is undone here and covers nothing.
      const t = video.currentTime, now = performance.now();
      const possible = 1.5 * (now - lastWall) / 1000 + 0.1;
      if (t > lastT + possible && !video.ended) { video.currentTime = lastT; return; }
      if (t >= lastT) for (let i = Math.floor(lastT / bin); i < Math.min(nbins, Math.ceil(t / bin)); i++) covered[i] = true;
      lastT = t; lastWall = now;
    };
    const start = () => {
      covered = covered.map(() => false); lastT = 0; plays += 1; lastWall = performance.now();
      video.currentTime = 0;
      playStart = performance.now();
      event(trial, "play", { n: plays });
      video.play().catch((e) => event(trial, "error", { play: String(e) }));
      play.hidden = true; replay.hidden = true;
    };
    play.onclick = start;
    replay.onclick = start;
    video.onended = () => {
      for (let i = Math.floor(lastT / bin); i < nbins; i++) if (i * bin >= lastT - 0.3) covered[i] = true;
      const frac = covered.filter(Boolean).length / nbins;
      const wall = Math.round(performance.now() - playStart);
      event(trial, "ended", { covered: frac, wall_ms: wall, n: plays });
      const full = frac >= 0.9 && wall >= 950 * spec.duration_s;
      replay.hidden = false;
      if (full && unlockedAt === null) {
        unlockedAt = performance.now();
        sets.forEach((f) => { f.disabled = false; });
        $("next").disabled = false;
        form.setAttribute("aria-disabled", "false");
        sets[0].querySelector("input").focus();
      }
    };
    form.onchange = (e) => {
      if (unlockedAt !== null && e.target.name) rt[e.target.name] = Math.round(performance.now() - unlockedAt);
    };
    document.onkeydown = (e) => {
      if (unlockedAt === null || e.altKey || e.ctrlKey || e.metaKey) return;
      const n = "12345".indexOf(e.key);
      if (n < 0) return;
      const inside = sets.find((f) => f.contains(document.activeElement));
      const target = (inside && !inside.querySelector("input:checked")) ? inside : sets.find((f) => !f.querySelector("input:checked")) || inside;
      if (!target) return;
      e.preventDefault();
      const input = target.querySelectorAll("input")[n];
      input.checked = true; input.focus();
      input.dispatchEvent(new Event("change", { bubbles: true }));
    };
    form.onsubmit = (e) => {
      e.preventDefault();
      if (unlockedAt === null || !form.reportValidity()) return;
      const answers = {};
      sets.forEach((f) => { answers[f.dataset.question] = f.querySelector("input:checked").value; });
      document.onkeydown = null;
      onDone(answers, rt);
    };
  }

  // ---- pages ---------------------------------------------------------------------------------
  const pages = {
    async device() {
      const check = async () => {
        $("device-retry").hidden = true;
        const res = await postRetry("device", {
          width: window.innerWidth, height: window.innerHeight,
          mobile: !!(navigator.userAgentData && navigator.userAgentData.mobile),
          touch: "ontouchstart" in window,
        });
        if (res.status === 200) { location.href = res.body.next; return; }
        $("device-status").textContent = res.body ? res.body.message : "The check failed.";
        $("device-retry").hidden = false;
      };
      $("device-retry").onclick = check;
      check();
    },
    async consent() {
      const answer = async (agree) => { const res = await postRetry("consent", { agree }); if (res.body && res.body.next) location.href = res.body.next; };
      $("consent-agree").onclick = () => answer(true);
      $("consent-decline").onclick = () => answer(false);
    },
    async instructions() {
      const state = await getState();
      runTrial(state.practice, 0, async (answers) => {
        event(0, "practice", { answers });
        await flush();
        const res = await postRetry("start", {});
        if (res.body && res.body.next) location.href = res.body.next;
      });
    },
    async trials() {
      await flush();
      const state = await getState();
      const queued = new Set(loadQ().filter((x) => x.path === "answers").map((x) => x.body.trial + ":" + x.body.question));
      const done = (t) => state.questions.every((q) => (state.answered[t] && state.answered[t][q.id]) || queued.has(t + ":" + q.id));
      $("trial-count").textContent = state.trials.length;
      const show = (i) => {
        if (i >= state.trials.length) return finish();
        const spec = state.trials[i];
        if (done(spec.trial)) return show(i + 1);
        $("trial-number").textContent = spec.trial;
        runTrial(spec, spec.trial, (answers, rt) => {
          for (const q of state.questions) {
            enqueue("answers", { trial: spec.trial, question: q.id, response: answers[q.id], rt_ms: Math.min(rt[q.id] || 0, 3600000), key: uid() });
          }
          show(i + 1);
        });
      };
      const finish = async () => {
        $("trial").hidden = true;
        $("trial-title").textContent = "Saving your answers…";
        await flush();
        const res = await postRetry("complete", {});
        if (res.status === 200) location.href = res.body.next;
        else $("trial-title").textContent = res.body ? res.body.message : "Could not complete.";
      };
      show(0);
    },
    complete() {}, ended() {},
  };
  pages[main.dataset.page]();
})();
