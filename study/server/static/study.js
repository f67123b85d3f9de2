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
  // Items leave localStorage only when the server has answered them (2xx, or a 4xx refusal that
  // no retry can change). One flush runs at a time; every enqueue, the `online` event and a timer
  // start one when none runs, so the queue can never stall with items waiting.
  function loadQ() { try { return JSON.parse(localStorage.getItem(QKEY) || "[]"); } catch (e) { return []; } }
  function saveQ(q) { localStorage.setItem(QKEY, JSON.stringify(q)); }
  // an item leaves the queue by its id (a batch of answers has no key of its own); items queued by
  // an older page have none and leave by their body's key
  const itemId = (x) => x.id || x.body.key;
  function enqueue(path, body) { const q = loadQ(); q.push({ path, body, id: uid() }); saveQ(q); showSaving(); flush(); }
  // the answers an item carries: a batch's items, or the single answer itself
  const answersOf = (x) => (x.path !== "answers" ? [] : x.body.answers || [x.body]);
  const banner = (on) => { if ($("offline")) $("offline").hidden = !on; };
  function notice(text) {
    const box = $("notice");
    if (!box) { console.warn(text); return; }
    box.textContent = text + " (Click to close.)";
    box.hidden = false;
    box.onclick = () => { box.hidden = true; };
  }
  let waitingSince = null;
  function showSaving() {
    // the count of items not yet acknowledged, shown once they wait for more than a moment
    const box = $("save-status");
    const n = loadQ().length;
    if (!n) { waitingSince = null; if (box) box.hidden = true; return; }
    if (waitingSince === null) waitingSince = performance.now();
    const offline = $("offline") && !$("offline").hidden;
    if (box && (offline || performance.now() - waitingSince > 1500)) {
      box.hidden = false;
      box.textContent = "Saving\u2026 " + n + (n === 1 ? " item" : " items") + " waiting to be sent";
    }
  }
  let wake = null;
  function sleep(ms) {
    return new Promise((resolve) => {
      const timer = setTimeout(resolve, ms);
      wake = () => { clearTimeout(timer); resolve(); };
    });
  }
  // a 4xx refusal is final (the item is dropped: no retry can change it); say what it means
  let stale = false;  // another tab or browser answered: the trial list must be fetched again
  function onRefusal(item, res) {
    const code = res.body && res.body.error;
    console.warn("refused", item, res.body);
    if (code === "session_ended") { goEnded(); return; }
    if (item.path !== "answers") return;
    if (code === "conflict" || code === "trial_order" || code === "already_completed") {
      stale = true;
      notice("Video " + answersOf(item)[0].trial + " was already answered in another tab or window of this " +
        "study; the answers given there are kept. Please use only one tab: this one goes on with " +
        "the next open video.");
    }
  }
  // the server ended the session early (failed checks, problem reports): go to the page it says
  let ending = false;
  async function goEnded() {
    if (ending) return;
    ending = true;
    const state = await getState();
    location.href = state.page;
  }
  let flushing = null;
  function flush() {
    if (flushing) return flushing;
    flushing = (async () => {
      await null;  // `flushing` holds this promise before the loop can end and clear it
      let delay = 400;
      try {
        for (;;) {
          const q = loadQ();
          showSaving();
          if (!q.length) { if (navigator.onLine) banner(false); return; }
          const item = q[0];
          let res = null;
          try { res = await post(item.path, item.body); } catch (e) { res = null; }
          if (res && res.status < 500 && res.status !== 429) {
            if (res.status >= 400) onRefusal(item, res);
            else if (res.body && res.body.ended) goEnded();
            saveQ(loadQ().filter((x) => itemId(x) !== itemId(item)));
            banner(false);
            delay = 400;
          } else {
            banner(true);
            showSaving();
            await sleep(delay);
            delay = Math.min(delay * 2, 5000);
          }
        }
      } finally {
        flushing = null;
      }
    })();
    return flushing;
  }
  setInterval(() => { showSaving(); if (loadQ().length) flush(); }, 2000);  // a safety net
  function event(trial, type, data) { enqueue("events", { trial, type, key: uid(), data: data || {} }); }
  async function postRetry(path, body) {
    for (let delay = 400; ; delay = Math.min(delay * 2, 5000)) {
      try {
        const res = await post(path, body);
        if (res.status < 500 && res.status !== 429) { banner(false); return res; }
      } catch (e) { /* offline: retry */ }
      banner(true);
      await sleep(delay);
    }
  }
  // the instructions and trials pages carry the state they start from (no request of their own)
  function embeddedState() {
    const box = $("b2f-state");
    try { return box ? JSON.parse(box.textContent) : null; } catch (e) { return null; }
  }
  async function getState() {
    for (let delay = 400; ; delay = Math.min(delay * 2, 5000)) {
      try {
        const r = await fetch(API + "/state", { credentials: "same-origin" });
        if (r.ok) { banner(false); return r.json(); }
      } catch (e) { /* retry */ }
      banner(true);
      await sleep(delay);
    }
  }
  window.addEventListener("online", () => { if (wake) wake(); flush(); });
  window.addEventListener("offline", () => banner(true));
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

  // ---- media loading with bounded retries (server settings VIDEO_TRIES, VIDEO_STALL_S) --------
  const MAX_LOAD_TRIES = Math.max(1, parseInt(main.dataset.videoTries || "4", 10));  // the first load + retries
  const STALL_MS = 1000 * parseFloat(main.dataset.videoStallS || "12");  // no progress this long: a failed try
  const SLOW_MS = 1000 * parseFloat(main.dataset.videoSlowS || "10");    // ... this long: say it is slow
  const MAX_SCALE = parseFloat(main.dataset.maxScale || "2");            // never upscaled further
  const PROBLEM_MS = 1000 * parseFloat(main.dataset.problemAfterS || "3"); // playback before "Report a problem"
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

  // ---- the video as large as the window allows: [1, MAX_SCALE] x its rendered size -------------
  // Everything but the video has a fixed height (study.css); the video gets the rest of the
  // window, at least its rendered size (the device check guarantees room for that).
  let shown = null;  // [width, height] of the video on screen, CSS pixels
  let fitTimer = null;
  function fitVideo(spec) {
    const box = $("video-box"), video = $("video");
    if (!box || box.offsetParent === null) return;
    const w = spec ? spec.width : +box.dataset.width, h = spec ? spec.height : +box.dataset.height;
    const bw = +box.dataset.width, bh = +box.dataset.height;  // the package's largest video
    const rest = main.getBoundingClientRect().height - box.getBoundingClientRect().height;  // title, controls, questions, Next, padding
    const availW = box.parentElement.getBoundingClientRect().width, availH = window.innerHeight - rest;
    // whole hundredths: the sub-pixel slack of the minimum viewport leaves the rendered size as is
    const scale = Math.max(1, Math.floor(100 * Math.min(MAX_SCALE, availW / bw, availH / bh)) / 100);
    box.style.width = Math.floor(bw * scale) + "px";
    box.style.height = Math.floor(bh * scale) + "px";
    video.style.width = Math.floor(w * scale) + "px";
    video.style.height = Math.floor(h * scale) + "px";
    shown = [Math.floor(w * scale), Math.floor(h * scale)];
  }

  // ---- one trial: preload, play without seeking, unlock after a full viewing -----------------
  // The trial's plays and endings are not sent one by one: they go with its answers (`onDone`'s
  // third argument), one request per trial; a long run of replays is sent ahead in a batch.
  const MAX_VIEWING = 16;
  function runTrial(spec, trial, onDone) {
    currentTrial = trial;
    const video = $("video"), play = $("play"), replay = $("replay"), form = $("questions");
    const status = $("trial-status"), failed = $("video-failed");
    const sets = Array.from(form.querySelectorAll("fieldset.question"));
    const bin = 0.1, nbins = Math.max(1, Math.ceil(spec.duration_s / bin));
    const TODO = "Watch the whole video: the questions unlock when it has ended.";
    let covered = new Array(nbins).fill(false), lastT = 0, lastWall = 0, playStart = 0, unlockedAt = null, plays = 0;
    // loading: `tries` counts loads started; `tryOver` is true once the current try has failed
    // (so a try is counted once, however many error or watchdog signals it gives)
    let tries = 0, tryOver = false, isReady = false, gaveUp = false, watchdog = null, lastProgress = 0, loadStart = 0;
    let playing = false;  // this play has shown its first frame (a `waiting` before it is no stall)
    const rt = {};
    let viewing = [];
    const view = (type, data) => {
      viewing.push({ trial, type, key: uid(), data });
      if (viewing.length >= MAX_VIEWING) { enqueue("events", { events: viewing }); viewing = []; }
    };
    form.reset();
    sets.forEach((f) => { f.disabled = true; f.classList.remove("current"); });
    $("next").disabled = true;
    form.setAttribute("aria-disabled", "true");
    play.disabled = true; play.hidden = false; replay.hidden = true; failed.hidden = true;
    $("loading").hidden = false; $("load-progress").value = 0;
    status.textContent = TODO;
    fitVideo(spec);
    window.onresize = () => { clearTimeout(fitTimer); fitTimer = setTimeout(() => fitVideo(spec), 150); };
    video.removeAttribute("poster");
    video.playbackRate = 1; video.defaultPlaybackRate = 1;
    if (spec.poster) loadPoster(spec.poster, video, trial);
    const active = () => currentTrial === trial && !isReady && !gaveUp;
    const load = () => {
      tries += 1; tryOver = false; lastProgress = performance.now();
      video.src = spec.video;
      video.load();
    };
    const ready = () => {
      if (isReady) return;
      isReady = true; clearInterval(watchdog);
      play.disabled = false; $("load-progress").value = 100; $("loading").hidden = true;
      failed.hidden = true;
      if (unlockedAt === null) status.textContent = "Press Play video. " + TODO;
    };
    const giveUp = (code) => {
      gaveUp = true; clearInterval(watchdog);
      $("loading").hidden = true; play.disabled = true;
      failed.hidden = false;
      status.textContent = "The video could not be loaded (" + tries + (tries === 1 ? " try" : " tries") + ").";
      offerReport();
      event(trial, "video_failed", { code, attempts: tries, video: spec.video });
    };
    const failedTry = (code) => {
      if (!active() || tryOver) return;
      tryOver = true;
      event(trial, "error", { code, attempt: tries });
      if (!navigator.onLine) {  // offline: not the video's fault; this try is not counted, load again once back
        tries -= 1;
        status.textContent = "No connection: the video loads when the connection is back.";
        window.addEventListener("online", () => { if (active()) load(); }, { once: true });
        return;
      }
      if (tries >= MAX_LOAD_TRIES) return giveUp(code);
      status.textContent = "The video is slow to load; trying again (try " + (tries + 1) + " of " + MAX_LOAD_TRIES + ")\u2026";
      setTimeout(() => { if (active()) load(); }, 1000 * 2 ** (tries - 1));
    };
    const startWatchdog = () => {
      clearInterval(watchdog);
      loadStart = performance.now();
      watchdog = setInterval(() => {
        if (!active() || !navigator.onLine) return;
        const now = performance.now();
        if (!tryOver && now - lastProgress > STALL_MS) failedTry("stalled");
        else if (!tryOver && now - loadStart > SLOW_MS && tries <= 1)
          status.textContent = "The video is slow to load; still trying (try " + tries + " of " + MAX_LOAD_TRIES + ")\u2026";
      }, 250);
    };
    $("video-retry").onclick = () => {
      tries = 0; gaveUp = false; failed.hidden = true; $("loading").hidden = false;
      status.textContent = "Loading the video again\u2026";
      startWatchdog(); load();
    };
    $("video-reload").onclick = () => location.reload();
    // "Report a problem": offered PROBLEM_MS after Play is pressed (or when the video cannot load);
    // one report per video, sent at once (not queued): the answer may end the session
    const report = $("report-problem"), problemBox = $("problem-box");
    let problemTimer = null, reported = false;
    const offerReport = () => { if (report && currentTrial === trial && !reported) report.hidden = false; };
    if (report) {
      report.hidden = true; problemBox.hidden = true; problemBox.reset();
      report.onclick = () => { problemBox.hidden = false; };
      $("problem-cancel").onclick = () => { problemBox.hidden = true; };
      problemBox.onsubmit = async (e) => {
        e.preventDefault();
        const picked = problemBox.querySelector("input[name=problem]:checked");
        if (!picked) return;
        const text = $("problem-text").value.trim();
        const reason = (picked.value === "other" && text ? "other: " + text : picked.value).slice(0, 300);
        reported = true; report.hidden = true; $("problem-send").disabled = true;
        const res = await postRetry("events", { trial, type: "problem", key: uid(), data: { reason } });
        $("problem-send").disabled = false;
        problemBox.hidden = true;
        if (res.body && (res.body.ended || res.body.error === "session_ended")) return goEnded();
        status.textContent = "Thank you: the problem was reported. Please go on if you can (Replay, or Try again).";
      };
    }
    startWatchdog();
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
    video.onplaying = () => { playing = true; };
    video.onwaiting = () => {
      // a real stall: playback had shown frames and is not seeking (each play seeks to 0 first)
      if (playing && !video.seeking && !video.ended) event(trial, "stall", { t: video.currentTime });
    };
    video.onratechange = () => {
      if (video.playbackRate === 1 && video.defaultPlaybackRate === 1) return;
      video.playbackRate = 1; video.defaultPlaybackRate = 1;
      status.textContent = "The video plays at normal speed only (a browser extension or setting tried to change it).";
    };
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
      if (t > lastT + possible && !video.ended) {
        video.currentTime = lastT;
        status.textContent = "Skipping ahead or speeding up is undone: the video must be watched at normal speed.";
        return;
      }
      if (t >= lastT) for (let i = Math.floor(lastT / bin); i < Math.min(nbins, Math.ceil(t / bin)); i++) covered[i] = true;
      lastT = t; lastWall = now;
    };
    const start = () => {
      covered = covered.map(() => false); lastT = 0; plays += 1; lastWall = performance.now();
      playing = false;
      video.playbackRate = 1;
      video.currentTime = 0;
      playStart = performance.now();
      view("play", { n: plays, shown });
      clearTimeout(problemTimer);
      problemTimer = setTimeout(offerReport, PROBLEM_MS);
      video.play().catch((e) => event(trial, "error", { play: String(e) }));
      play.hidden = true; replay.hidden = true;
      if (unlockedAt === null) status.textContent = "Playing\u2026 the questions unlock when the video has ended.";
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
      view("ended", { covered: frac, wall_ms: wall, n: plays });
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
      if (unlockedAt === null || e.altKey || e.ctrlKey || e.metaKey || e.target.id === "problem-text") return;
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
      clearTimeout(problemTimer);
      onDone(answers, rt, viewing);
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
          touch: "ontouchstart" in window || navigator.maxTouchPoints > 0,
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
      const pending = Promise.resolve(embeddedState() || getState());  // an early click is not lost
      $("show-instructions").onclick = () => { $("instructions-box").hidden = !$("instructions-box").hidden; };
      $("begin-practice").onclick = async () => {
        const state = await pending;
        $("instructions-box").hidden = true;
        $("begin-practice").hidden = true;
        $("practice-box").hidden = false;
        watchViewport(state.min_viewport);
        window.scrollTo(0, 0);
        runTrial(state.practice, 0, async (answers, rt, viewing) => {
          // the practice's events go with the start of the trials (one request)
          await flush();
          const events = [...viewing, { trial: 0, type: "practice", key: uid(), data: { answers } }];
          const res = await postRetry("start", { events });
          if (res.body && res.body.next) location.href = res.body.next;
        });
      };
    },
    async trials() {
      // the page's own state; answers still queued in this browser count as given (`done`)
      const state = embeddedState() || (await flush(), await getState());
      flush();
      watchViewport(state.min_viewport);
      // a trial is done when the server holds its answers or they wait in this browser's queue
      const done = (t) => {
        const queued = new Set(loadQ().flatMap(answersOf).map((a) => a.trial + ":" + a.question));
        return state.questions.every((q) => (state.answered[t] && state.answered[t][q.id]) || queued.has(t + ":" + q.id));
      };
      const refresh = async () => {  // another tab or browser may have answered meanwhile
        stale = false;
        await flush();
        state.answered = (await getState()).answered;
      };
      $("trial-count").textContent = state.trials.length;
      const show = async (i) => {
        if (stale) { await refresh(); i = 0; }
        while (i < state.trials.length && done(state.trials[i].trial)) i += 1;
        if (i >= state.trials.length) return finish();
        const spec = state.trials[i];
        $("finish").hidden = true; $("trial").hidden = false; $("trial-title").hidden = false;
        $("trial-number").textContent = spec.trial;
        runTrial(spec, spec.trial, (answers, rt, viewing) => {
          // the trial's answers and its viewing in one request (each item idempotent on the server)
          const body = { answers: state.questions.map((q) => (
            { trial: spec.trial, question: q.id, response: answers[q.id], rt_ms: Math.min(rt[q.id] || 0, 3600000), key: uid() })) };
          if (viewing.length) body.events = viewing;
          enqueue("answers", body);
          show(i + 1);
        });
      };
      const finish = async () => {
        $("trial").hidden = true; $("trial-title").hidden = true; $("finish").hidden = false;
        $("finish-retry").hidden = true;
        $("finish-title").textContent = "Saving your answers\u2026";
        $("finish-detail").textContent = "Please keep this page open until your completion code is shown.";
        for (;;) {
          await flush();
          const res = await postRetry("complete", {});
          if (res.status === 200) { location.href = res.body.next; return; }
          const code = res.body && res.body.error;
          if (code === "session_ended") return goEnded();
          if (code === "incomplete") {
            if (loadQ().length) continue;  // still sending
            await refresh();
            if (state.trials.some((t) => !done(t.trial))) {
              notice("Some answers did not reach the server (perhaps they were given in another tab). " +
                "Please answer the remaining video(s) here.");
              return show(0);
            }
            await sleep(2000);  // the server has not caught up yet: ask again
            continue;
          }
          $("finish-title").textContent = "Your answers could not be completed";
          $("finish-detail").textContent = (res.body && res.body.message) || "The server refused the completion.";
          $("finish-retry").hidden = false;
          $("finish-retry").onclick = finish;
          return;
        }
      };
      show(0);
    },
    complete() { flush(); },  // what the trials page's unload queued (a blur event) is sent too
    ended() { flush(); },
  };
  pages[main.dataset.page]();
})();
