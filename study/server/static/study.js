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

  // ---- the window must keep holding the video and the questions (re-checked on resize) --------
  function watchViewport(min) {
    let last = null;
    const check = () => {
      const small = window.innerWidth < min[0] || window.innerHeight < min[1];
      const box = $("too-small");
      if (box) {
        box.hidden = !small;
        box.textContent = small ? "Your window is now " + window.innerWidth + "\u00d7" + window.innerHeight +
          " pixels; the study needs at least " + min[0] + "\u00d7" + min[1] +
          ". Please make it larger (or zoom out) so the video and all questions fit." : "";
      }
      if (small !== last) { event(currentTrial, "viewport", { width: window.innerWidth, height: window.innerHeight, small }); last = small; }
    };
    let timer = null;
    window.addEventListener("resize", () => { clearTimeout(timer); timer = setTimeout(check, 250); });
    check();
  }

  // ---- media loading with bounded retries --------------------------------------------------
  const MAX_LOAD_TRIES = 4;          // the first load and 3 retries (1 s, 2 s, 4 s apart)
  const STALL_MS = 12000;            // no loading progress for this long counts as a failed try
  function loadPoster(url, video, trial) {
    // the poster shows the A/B labels before play; after a dropped connection it is fetched again
    let tries = 0;
    const attempt = () => {
      const img = new Image();
      img.onload = () => { if (currentTrial === trial) video.poster = url; };
      img.onerror = () => {
        tries += 1;
        if (tries > 6 || currentTrial !== trial) return;
        if (!navigator.onLine) window.addEventListener("online", attempt, { once: true });
        else setTimeout(attempt, 500 * 2 ** tries);
      };
      img.src = url;
    };
    attempt();
  }

  // ---- one trial: preload, play without seeking, unlock after a full viewing -----------------
  function runTrial(spec, trial, onDone) {
    currentTrial = trial;
    const video = $("video"), play = $("play"), replay = $("replay"), form = $("questions");
    const status = $("trial-status"), failed = $("video-failed");
    const sets = Array.from(form.querySelectorAll("fieldset.question"));
    const bin = 0.1, nbins = Math.max(1, Math.ceil(spec.duration_s / bin));
    let covered = new Array(nbins).fill(false), lastT = 0, lastWall = 0, playStart = 0, unlockedAt = null, plays = 0;
    let tries = 0, isReady = false, gaveUp = false, watchdog = null, lastProgress = 0;
    const rt = {};
    form.reset();
    sets.forEach((f) => { f.disabled = true; f.classList.remove("current"); });
    $("next").disabled = true;
    form.setAttribute("aria-disabled", "true");
    play.disabled = true; play.hidden = false; replay.hidden = true; failed.hidden = true;
    $("loading").hidden = false; $("load-progress").value = 0;
    status.textContent = "Watch the whole video: the questions unlock when it has ended.";
    video.width = spec.width; video.height = spec.height;
    video.removeAttribute("poster");
    if (spec.poster) loadPoster(spec.poster, video, trial);
    const load = () => {
      tries += 1; lastProgress = performance.now();
      video.src = spec.video;
      video.load();
    };
    const ready = () => {
      if (isReady) return;
      isReady = true; clearInterval(watchdog);
      play.disabled = false; $("load-progress").value = 100; $("loading").hidden = true;
    };
    const giveUp = (code) => {
      gaveUp = true; clearInterval(watchdog);
      $("loading").hidden = true; play.disabled = true;
      failed.hidden = false;
      status.textContent = "The video could not be loaded.";
      event(trial, "video_failed", { code, attempts: tries, video: spec.video });
    };
    const failedTry = (code) => {
      if (isReady || gaveUp || currentTrial !== trial) return;
      event(trial, "error", { code, attempt: tries });
      if (!navigator.onLine) {  // offline: not the video's fault; load again once the connection is back
        window.addEventListener("online", () => { if (currentTrial === trial && !isReady) load(); }, { once: true });
        return;
      }
      if (tries >= MAX_LOAD_TRIES) return giveUp(code);
      setTimeout(() => { if (currentTrial === trial && !isReady) load(); }, 1000 * 2 ** (tries - 1));
    };
    watchdog = setInterval(() => {
      if (!isReady && !gaveUp && navigator.onLine && performance.now() - lastProgress > STALL_MS) failedTry("stalled");
    }, 1000);
    $("video-retry").onclick = () => { tries = 0; gaveUp = false; failed.hidden = true; $("loading").hidden = false;
      clearInterval(watchdog); watchdog = setInterval(() => {
        if (!isReady && !gaveUp && navigator.onLine && performance.now() - lastProgress > STALL_MS) failedTry("stalled");
      }, 1000); load(); };
    $("video-reload").onclick = () => location.reload();
    load();
    video.onprogress = () => {
      lastProgress = performance.now();
      if (video.duration && video.buffered.length) {
        const end = video.buffered.end(video.buffered.length - 1);
        $("load-progress").value = Math.round(100 * end / video.duration);
        if (end >= video.duration - 0.05) ready();
      }
    };
    video.oncanplaythrough = ready;
    video.onwaiting = () => { if (plays) event(trial, "stall", { t: video.currentTime }); };
    video.onerror = () => {
      const code = video.error ? video.error.code : 0;
      if (isReady) { event(trial, "error", { code, playing: true }); return; }
      failedTry(code);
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
      if (unlockedAt === null) status.textContent = "Playing… the questions unlock when the video has ended.";
    };
    play.onclick = start;
    replay.onclick = start;
    // the question the next 1-5 key answers: the focused unanswered one, else the first unanswered
    const target = () => {
      const inside = sets.find((f) => f.contains(document.activeElement));
      return (inside && !inside.querySelector("input:checked")) ? inside : sets.find((f) => !f.querySelector("input:checked")) || inside;
    };
    const cue = () => {
      const t = unlockedAt === null ? null : target();
      sets.forEach((f) => f.classList.toggle("current", f === t && !f.querySelector("input:checked")));
    };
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
        status.textContent = "Now answer the questions (mouse, or keys 1\u20135 for the highlighted one), then press Next.";
        sets[0].querySelector("input").focus({ preventScroll: true });
        cue();
      } else if (unlockedAt === null) {
        status.textContent = "Please watch the whole video once without skipping; press Replay.";
      }
    };
    form.onchange = (e) => {
      if (unlockedAt !== null && e.target.name) rt[e.target.name] = Math.round(performance.now() - unlockedAt);
      cue();
    };
    form.onfocusin = cue;
    document.onkeydown = (e) => {
      if (unlockedAt === null || e.altKey || e.ctrlKey || e.metaKey) return;
      const n = "12345".indexOf(e.key);
      if (n < 0) return;
      const t = target();
      if (!t) return;
      e.preventDefault();
      const input = t.querySelectorAll("input")[n];
      input.checked = true; input.focus({ preventScroll: true });
      input.dispatchEvent(new Event("change", { bubbles: true }));
    };
    form.onsubmit = (e) => {
      e.preventDefault();
      if (unlockedAt === null || !form.reportValidity()) return;
      const answers = {};
      sets.forEach((f) => { answers[f.dataset.question] = f.querySelector("input:checked").value; });
      document.onkeydown = null;
      clearInterval(watchdog);
      onDone(answers, rt);
    };
  }

  // ---- pages ---------------------------------------------------------------------------------
  const pages = {
    async device() {
      let busy = false, done = false;
      const check = async () => {
        if (busy || done) return;
        busy = true;
        const res = await postRetry("device", {
          width: window.innerWidth, height: window.innerHeight,
          mobile: !!(navigator.userAgentData && navigator.userAgentData.mobile),
          touch: "ontouchstart" in window,
        });
        busy = false;
        if (res.status === 200) { done = true; location.href = res.body.next; return; }
        $("device-status").textContent = res.body ? res.body.message : "The check failed.";
        if (res.body && res.body.error === "too_small") { $("device-help").hidden = false; return; }
        done = true;  // a phone or tablet: nothing to retry here (the message says what to do)
        $("device-help").hidden = true;
        $("device-status").classList.add("error");
      };
      $("device-retry").onclick = check;
      let timer = null;
      window.addEventListener("resize", () => { clearTimeout(timer); timer = setTimeout(check, 400); });
      check();
    },
    async consent() {
      const answer = async (agree) => { const res = await postRetry("consent", { agree }); if (res.body && res.body.next) location.href = res.body.next; };
      $("consent-agree").onclick = () => answer(true);
      $("consent-decline").onclick = () => answer(false);
    },
    async instructions() {
      const pending = getState();  // the handlers are set at once: an early click is not lost
      $("show-instructions").onclick = () => { $("instructions-box").hidden = !$("instructions-box").hidden; };
      $("begin-practice").onclick = async () => {
        const state = await pending;
        $("instructions-box").hidden = true;
        $("begin-practice").hidden = true;
        $("practice-box").hidden = false;
        watchViewport(state.min_viewport);
        window.scrollTo(0, 0);
        runTrial(state.practice, 0, async (answers) => {
          event(0, "practice", { answers });
          await flush();
          const res = await postRetry("start", {});
          if (res.body && res.body.next) location.href = res.body.next;
        });
      };
    },
    async trials() {
      await flush();
      const state = await getState();
      watchViewport(state.min_viewport);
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
