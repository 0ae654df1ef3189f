// The labelling page: shows a pair of clips (or several to rank), sends the labeller's judgement,
// shows progress. A query may also ask for moments (steps of a clip marked good or bad, by key
// while it plays or by dragging on its timeline), ratings (each clip scored 1-5) and corrections
// (at a step of a clip, paused there, the action that should have been taken).
"use strict";

const LABELLER_RE = /^[A-Za-z0-9_.@+ -]{1,64}$/;
const KEYS = {
  ArrowLeft: "left", "1": "left",
  ArrowRight: "right", "2": "right",
  ArrowUp: "equal", "3": "equal",
  ArrowDown: "incomparable", "0": "incomparable",
};
// A task judged by ear: a plays the left clip, d the right one, s both in turn.
const PLAY_KEYS = { a: "left", d: "right", s: "both" };
// Moments: for the clip in focus while it plays, g marks what was just seen good, b bad; c clears
// that clip's marks. Tab (Shift+Tab) moves the focus on (back); so does the mouse.
const MOMENT_KEYS = { g: true, b: false };
const CLEAR_KEY = "c";
// One answer carries at most this many moments (the API's bound).
const MAX_MOMENTS = 64;
const RATING_SCALE = 5;
// A key press credits the steps seen this long before it, in seconds (the server's
// REACTION_WINDOW_SECONDS); the timeline shows that window.
const REACTION_WINDOW = [1.0, 0.2];
// The clips of a query that asks for moments play at most this many steps a second, so that a
// press credits a few steps, not the whole clip (the server's MOMENT_STEPS_PER_SECOND).
const MOMENT_STEPS_PER_SECOND = 20;
// Corrections, for the clip in focus: k or Space pauses it (and plays it on), , and . step it one
// frame back or on; then, at the step it shows, the action it should have taken: for discrete
// actions the key of that action (CORRECTION_KEYS, in the order of the run's actions), for
// continuous ones [ and ] pick a dimension and - or + asks for less or more of it. z takes the
// clip's last correction back; c (which clears its marks) clears its corrections too.
const PAUSE_KEYS = ["k", " "];
const FRAME_KEYS = { ",": -1, ".": 1 };
const CORRECTION_KEYS = "qwertyiophjlmnvxf";
const DIMENSION_KEYS = { "[": -1, "]": 1 };
const DIRECTION_KEYS = { "-": -1, "+": 1, "=": 1 };  // = (+ without Shift) where no ranking ties
const TAKE_BACK_KEY = "z";
const MAX_CORRECTIONS = 64;
const CORRECTION_COLOUR = "#6a1b9a";
const GOOD_COLOUR = "#2e7d32";
const BAD_COLOUR = "#c62828";
const STATUS_EVERY_MS = 5000;
const RETRY_EMPTY_MS = 2000;
// A next pair slower than this gets a word on why the page waits.
const SLOW_NEXT_MS = 700;

const token = new URLSearchParams(location.search).get("token") || "";
// A token in the address has been set as this page's cookie by the server, which every request
// and clip of the page then carries: keep it out of the address bar, the history and screenshots.
if (token) history.replaceState(null, "", location.pathname + location.hash);
const $ = (id) => document.getElementById(id);

// The state the page is in; window.rlhp exposes it for the browser test and for curious users.
const state = {
  labeller: "",
  current: null,      // {query_id, clips, asks, labeller}
  ids: [],            // the canvas ids of the clips shown, by position
  ranking: [],        // while ranking: the tiers placed so far, best first (positions)
  tieNext: false,     // the next clip placed joins the last tier
  busy: false,
  answered: 0,
  players: {},        // canvas id -> {image, clip, frame, audio}
  heard: {},          // canvas id -> times its sound has been played to the end (this query)
  policySegment: null,
  focus: 0,           // the position of the clip in focus: moment and rating keys act on it
  marks: [],          // moments as the API takes them: {position, good, step} or {..., start, end}
  ratings: {},        // position -> 1…5
  markBad: false,     // a span dragged on a timeline marks bad steps (Shift: the other kind)
  drag: null,         // {position, from, to, good} while a span is being dragged
  corrections: [],    // as the API takes them: {position, step, action} or {..., dimension,
                      // direction}
  dimension: 0,       // the dimension of a continuous action that - and + correct
  scrub: null,        // the position whose timeline is being pressed to pick a step
};
window.rlhp = state;

function anonymousId() {
  const bytes = new Uint8Array(4);
  crypto.getRandomValues(bytes);
  return "anon-" + Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
}

function setupLabeller() {
  const input = $("labeller");
  let name = localStorage.getItem("rlhpLabeller");
  if (!name || !LABELLER_RE.test(name)) {
    name = anonymousId();
    localStorage.setItem("rlhpLabeller", name);
  }
  state.labeller = name;
  input.value = name;
  // Enter leaves the field, so that the arrow keys answer again.
  input.addEventListener("keydown", (event) => {
    if (event.key === "Enter") {
      input.blur();
    }
  });
  input.addEventListener("input", () => {
    const value = input.value.trim();
    const ok = LABELLER_RE.test(value);
    input.classList.toggle("invalid", !ok);
    if (ok) {
      state.labeller = value;
      localStorage.setItem("rlhpLabeller", value);
    }
  });
}

async function api(path, options = {}) {
  const headers = Object.assign({ "X-Rlhp-Token": token }, options.headers || {});
  return fetch(path, Object.assign({}, options, { headers, cache: "no-store" }));
}

function say(text, isError = false) {
  const el = $("message");
  el.textContent = text;
  el.classList.toggle("error", isError);
}

async function loadClip(clip) {
  const image = new Image();
  image.src = clip.url; // the cookie carries the token
  await image.decode();
  let audio = null;
  if (clip.sound_url) {
    audio = new Audio();
    audio.preload = "auto";
    await new Promise((resolve, reject) => {
      audio.addEventListener("canplaythrough", resolve, { once: true });
      audio.addEventListener("error", () => reject(new Error("sound")), { once: true });
      audio.src = clip.sound_url;
      audio.load();
    });
  }
  return { image, audio };
}

// Frames per second to play a clip at: its own, or slower where its query asks for moments.
function playFps(clip, asks) {
  if (!(asks || []).includes("moments")) {
    return clip.fps;
  }
  return Math.min(clip.fps, MOMENT_STEPS_PER_SECOND * clip.frames / stepsOf(clip));
}

function show(canvasId, clip, loaded, fps = clip.fps) {
  const canvas = $(canvasId);
  canvas.width = clip.width;
  canvas.height = clip.height;
  const { image, audio } = loaded;
  // held: the frame a paused clip shows (null while it plays).
  state.players[canvasId] = { image, clip, frame: -1, audio, fps, held: null };
  if (audio) {
    // A slower clip is heard slower too (at its pitch): what is heard is what is shown.
    audio.defaultPlaybackRate = audio.playbackRate = fps / clip.fps;
    audio.addEventListener("ended", () => {
      state.heard[canvasId] = (state.heard[canvasId] || 0) + 1;
      const next = state.playAfter;
      state.playAfter = null;
      if (next) {
        play(next);
      }
    });
  }
}

// Play one clip's sound from its start, silencing the others.
function play(canvasId) {
  for (const [id, player] of Object.entries(state.players)) {
    if (player.audio && id !== canvasId) {
      player.audio.pause();
    }
  }
  const player = state.players[canvasId];
  if (!player || !player.audio) {
    return;
  }
  if (state.ids.includes(canvasId)) {
    setFocus(state.ids.indexOf(canvasId));  // g and b mark the clip being heard
  }
  player.held = null;
  $(canvasId).parentElement.classList.remove("held");
  player.audio.currentTime = 0;
  player.audio.play().catch((err) => say("Cannot play the sound (" + err.message + ").", true));
}

function onPlayKey(key) {
  const which = PLAY_KEYS[key];
  const ids = Object.keys(state.players).filter((id) => state.players[id].audio);
  if (!which || ids.length === 0) {
    return false;
  }
  if (which === "both") {
    state.playAfter = ids.includes("right") ? "right" : null;
    play(ids.includes("left") ? "left" : ids[0]);
  } else {
    state.playAfter = null;
    play(which);
  }
  return true;
}

function stop(canvasId) {
  const player = state.players[canvasId];
  if (player && player.audio) {
    player.audio.pause();
  }
  delete state.players[canvasId];
  const canvas = $(canvasId);
  canvas.getContext("2d").clearRect(0, 0, canvas.width, canvas.height);
  delete canvas.dataset.frame;
  delete canvas.dataset.step;
  delete canvas.dataset.held;
}

// One clock for every clip: the two clips of a pair show the same step at the same time.
const clockStart = performance.now();
function tick(now) {
  const seconds = (now - clockStart) / 1000;
  for (const [canvasId, player] of Object.entries(state.players)) {
    const { clip, image, audio, fps } = player;
    // A clip with sound shows the step being heard (its first while silent); others loop; a
    // paused one shows the frame it holds.
    const frame = player.held !== null
      ? player.held
      : audio
        ? Math.min(clip.frames - 1, audio.paused ? 0 : Math.floor(audio.currentTime * clip.fps))
        : Math.floor(seconds * fps) % clip.frames;
    if (frame !== player.frame) {
      const canvas = $(canvasId);
      const sx = (frame % clip.columns) * clip.width;
      const sy = Math.floor(frame / clip.columns) * clip.height;
      canvas.getContext("2d").drawImage(
        image, sx, sy, clip.width, clip.height, 0, 0, clip.width, clip.height);
      player.frame = frame;
      canvas.dataset.frame = String(frame);
      canvas.dataset.step = String(stepAt(clip, frame));
      canvas.dataset.held = String(player.held !== null);
      const position = state.ids.indexOf(canvasId);
      if (position >= 0 && (asksFor("moments") || asksFor("corrections"))) {
        drawTimeline(position);  // its playhead
      }
      if (position === state.focus && asksFor("corrections")) {
        showCorrectionTarget();
      }
    }
  }
  requestAnimationFrame(tick);
}

function enableAnswers(on) {
  for (const button of document.querySelectorAll(".answers button")) {
    button.disabled = !on;
  }
  if (on && isRanking()) {
    updateRanking();
  }
  if (on) {
    updateSend();
  }
}

// Whether the query shown asks for this kind of feedback (pairs, moments, ratings, corrections).
function asksFor(kind) {
  return state.current !== null && (state.current.asks || ["pairs"]).includes(kind);
}

function asksExtras() {
  return asksFor("moments") || asksFor("ratings") || asksFor("corrections");
}

function isRanking() {
  return state.current !== null && state.current.clips.length > 2 && asksFor("pairs");
}

// A clip's steps, and the step its frame k shows (frames may be fewer than steps, evenly spaced).
function stepsOf(clip) {
  return clip.steps || clip.frames;
}

function stepAt(clip, frame) {
  if (!clip.steps) {
    return frame;
  }
  return clip.frames > 1 ? Math.round(frame * (clip.steps - 1) / (clip.frames - 1)) : 0;
}

// The frame that shows a step (or the step nearest it, where frames are fewer than steps).
function frameOf(clip, step) {
  if (!clip.steps) {
    return Math.max(0, Math.min(clip.frames - 1, step));
  }
  return clip.steps > 1 ? Math.round(step * (clip.frames - 1) / (clip.steps - 1)) : 0;
}

function figure(canvasId, caption, size, position) {
  const fig = document.createElement("figure");
  fig.className = "clip";
  fig.dataset.position = String(position);
  const canvas = document.createElement("canvas");
  canvas.id = canvasId;
  canvas.width = canvas.height = size;
  canvas.setAttribute("aria-label", caption);
  const cap = document.createElement("figcaption");
  cap.textContent = caption;
  fig.append(canvas, cap, extrasOf(canvasId, caption, position));
  // The clip under the mouse is the one in focus (as is the last one clicked).
  fig.addEventListener("mouseenter", () => setFocus(position));
  fig.addEventListener("click", () => setFocus(position));
  return fig;
}

// Below a clip: its timeline (drag on it to mark steps, or press on it to pause the clip at a
// step), its rating buttons and its corrections, each shown when the query asks for them.
function extrasOf(canvasId, caption, position) {
  const extras = document.createElement("div");
  extras.className = "extras";
  extras.hidden = true;
  const bar = document.createElement("canvas");
  bar.id = canvasId + "-timeline";
  bar.className = "timeline";
  bar.width = 420;
  bar.height = 22;
  bar.setAttribute("aria-label", caption + ": its timeline; drag along it to mark steps");
  bar.title = "drag to mark these steps good (Shift: bad)";
  const row = document.createElement("div");
  row.className = "extras-row";
  const rating = document.createElement("div");
  rating.className = "rating";
  rating.setAttribute("role", "group");
  rating.setAttribute("aria-label", caption + ": rate it, 1 worst to 5 best");
  const label = document.createElement("span");
  label.textContent = "rate";
  rating.append(label);
  for (let value = 1; value <= RATING_SCALE; value++) {
    const button = document.createElement("button");
    button.type = "button";
    button.className = "rate";
    button.dataset.value = String(value);
    button.textContent = String(value);
    button.setAttribute("aria-pressed", "false");
    button.title = value === 1 ? "1: worst" : value === RATING_SCALE ? value + ": best" : "";
    button.addEventListener("click", () => rate(position, value, true));
    rating.append(button);
  }
  const clear = document.createElement("button");
  clear.type = "button";
  clear.className = "clear-marks";
  clear.textContent = "Clear marks";
  clear.title = "take this clip's marks back (c)";
  clear.addEventListener("click", () => clearMarks(position));
  row.append(rating, clear);
  const fixes = document.createElement("ul");
  fixes.className = "corrections";
  fixes.setAttribute("aria-label", caption + ": its corrections");
  extras.append(bar, row, fixes);
  // Marking or rating a clip neither places it in a ranking nor plays its sound.
  extras.addEventListener("click", (event) => {
    setFocus(position);
    event.stopPropagation();
  });
  setupTimeline(bar, position);
  return extras;
}

// Two canvases "left" and "right" for a pair; "clip-0" … for more, each with its key.
function layout(query) {
  const n = query.clips.length;
  const pairs = (query.asks || ["pairs"]).includes("pairs");
  const section = $("clips");
  const ids = n === 2 ? ["left", "right"] : Array.from({ length: n }, (_, i) => "clip-" + i);
  const have = Array.from(section.querySelectorAll("figure > canvas:first-child"), (c) => c.id);
  if (have.join() !== ids.join() || section.querySelectorAll(".extras").length !== n) {
    for (const id of have) {
      stop(id);
    }
    section.replaceChildren(...ids.map((id, i) => {
      const fig = figure(id, n === 2 ? id : "clip " + (i + 1), 256, i);
      if (n > 2) {
        fig.addEventListener("click", () => place(i));
      } else {
        fig.addEventListener("click", () => play(id)); // a clip with sound plays when clicked
      }
      return fig;
    }));
  }
  section.classList.toggle("many", n > 2);
  $("pair-answers").hidden = !pairs || n > 2;
  $("rank-answers").hidden = !pairs || n === 2;
  const kinds = query.asks || ["pairs"];
  const tasks = [["moments", "mark good and bad moments"], ["ratings", "rate each clip"],
                 ["corrections", "correct the actions taken"]]
    .filter(([kind]) => kinds.includes(kind)).map(([, words]) => words);
  const todo = tasks.length > 1
    ? tasks.slice(0, -1).join(", ") + ", and " + tasks[tasks.length - 1] : tasks[0] || "";
  document.querySelector("h1").textContent = pairs
    ? (n === 2 ? "Which clip is better?" : "Rank the clips, best first")
    : todo.charAt(0).toUpperCase() + todo.slice(1);
  state.ids = ids;
  return ids;
}

async function loadNext() {
  // Only the latest call shows its pair (an undo while the next pair loads starts another).
  const load = state.loads = (state.loads || 0) + 1;
  const stale = () => load !== state.loads;
  enableAnswers(false);
  state.current = null;
  const labeller = state.labeller;
  let response;
  // A pair whose clips are not drawn yet takes a moment: say why while the page waits.
  const slow = setTimeout(() => {
    const others = Math.max(0, (state.activeLabellers || 1) - 1);
    say("Drawing the clips of your next pair" +
        (others ? " (" + others + " other" + (others > 1 ? "s are" : " is") + " labelling, " +
                  "and clips are drawn as they are asked for)" : "") + "…");
  }, SLOW_NEXT_MS);
  try {
    response = await api("/api/next?labeller=" + encodeURIComponent(labeller));
  } catch (err) {
    clearTimeout(slow);
    if (stale()) {
      return;
    }
    say("Cannot reach the run (" + err.message + "); trying again…", true);
    setTimeout(loadNext, RETRY_EMPTY_MS);
    return;
  }
  clearTimeout(slow);
  if (stale()) {
    return;
  }
  if (response.status === 204) {
    for (const canvas of $("clips").querySelectorAll("figure > canvas:first-child")) {
      stop(canvas.id);
    }
    say("No clips waiting right now; the run will ask for more soon.");
    setTimeout(loadNext, RETRY_EMPTY_MS);
    return;
  }
  if (!response.ok) {
    const body = await response.json().catch(() => ({}));
    say("Could not get clips: " + (body.error || response.status) + "; trying again…", true);
    setTimeout(loadNext, RETRY_EMPTY_MS * 2);
    return;
  }
  const query = await response.json();
  try {
    const loaded = await Promise.all(query.clips.map(loadClip));
    if (stale()) {
      return;
    }
    const ids = layout(query);
    state.heard = {};
    state.playAfter = null;
    ids.forEach((id, i) => {
      show(id, query.clips[i], loaded[i], playFps(query.clips[i], query.asks));
    });
  } catch (err) {
    if (stale()) {
      return;
    }
    say("Could not load the clips; trying again…", true);
    setTimeout(loadNext, RETRY_EMPTY_MS);
    return;
  }
  if (stale()) {
    return;
  }
  state.ranking = [];
  state.tieNext = false;
  state.marks = [];
  state.ratings = {};
  state.drag = null;
  state.corrections = [];
  state.scrub = null;
  state.focus = 0;
  // The stopwatch: from the clips being shown to the answer (sent with it as seconds).
  state.current = Object.assign({ labeller, shownAt: performance.now() }, query);
  const heard = query.clips.some((clip) => clip.sound_url);
  restoreMarks(query);
  prepareExtras();
  if (!asksFor("pairs")) {
    say((heard ? "Listen (a plays the left clip, d the right one, s both in turn). " : "") +
        (asksFor("ratings") ? "Rate the clips" : asksFor("moments")
          ? "Mark what is good and bad" : "Pause a clip (k) where it went wrong and correct it") +
        "; Enter sends.");
  } else if (isRanking()) {
    say("Press the number of the best clip, then the next best, … (= before a number: tied " +
        "with the last). Enter sends; or click the clips in order.");
  } else if (heard) {
    say("Listen: a plays the left melody, d the right one, s both in turn (or click a clip). " +
        "Which is better? Use the buttons or the arrow keys.");
  } else {
    say("Which clip is better? Use the buttons or the arrow keys.");
  }
  enableAnswers(true);
}

// -- ranking -------------------------------------------------------------------------------

function placed() {
  return state.ranking.flat();
}

function place(position) {
  if (!isRanking() || state.busy || placed().includes(position) ||
      position >= state.current.clips.length) {
    return;
  }
  if (state.tieNext && state.ranking.length > 0) {
    state.ranking[state.ranking.length - 1].push(position);
  } else {
    state.ranking.push([position]);
  }
  state.tieNext = false;
  updateRanking();
}

function takeBack() {
  const last = state.ranking[state.ranking.length - 1];
  if (!last) {
    return false;
  }
  last.pop();
  if (last.length === 0) {
    state.ranking.pop();
  }
  state.tieNext = false;
  updateRanking();
  return true;
}

function ordinal(k) {
  return k + (k === 1 ? "st" : k === 2 ? "nd" : k === 3 ? "rd" : "th");
}

function updateRanking() {
  const n = state.current.clips.length;
  let rank = 1;
  const rankOf = {};
  for (const tier of state.ranking) {
    for (const p of tier) {
      rankOf[p] = (tier.length > 1 ? "tied " : "") + ordinal(rank);
    }
    rank += tier.length;
  }
  for (let i = 0; i < n; i++) {
    const fig = $("clip-" + i).parentElement;
    fig.classList.toggle("placed", i in rankOf);
    const caption = fig.querySelector("figcaption");
    caption.replaceChildren();
    const badge = document.createElement("span");
    badge.className = "rank";
    badge.textContent = rankOf[i] || "";
    caption.append(badge, (rankOf[i] ? " · " : "") + "press " + (i + 1));
  }
  $("rank-submit").disabled = placed().length !== n;
  $("rank-back").disabled = state.ranking.length === 0;
  $("rank-tie").disabled = state.ranking.length === 0;
  $("rank-tie").classList.toggle("on", state.tieNext);
}

// -- answers -------------------------------------------------------------------------------

async function send(answerFields) {
  const current = state.current;
  if (!current || state.busy) {
    return;
  }
  state.busy = true;
  enableAnswers(false);
  say("Saving…");
  const kept = keptMarks(current);
  try {
    const response = await api("/api/label", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(Object.assign(
        { query_id: current.query_id, labeller: current.labeller,
          seconds: Math.min(86400, Math.round((performance.now() - current.shownAt) / 10) / 100) },
        answerFields)),
    });
    if (response.ok) {
      const saved = await response.json();
      state.answered += 1;
      showUndo({ label_id: saved.label_id, labeller: current.labeller }, kept);
      refreshStatus();
      state.busy = false;
      await loadNext();
    } else if (response.status === 404 || response.status === 409) {
      const body = await response.json().catch(() => ({}));
      say("Those clips were no longer yours (" + (body.error || response.status) + "). Next…");
      state.busy = false;
      await loadNext();
    } else {
      const body = await response.json().catch(() => ({}));
      say("Not saved: " + (body.error || response.status) + ". Try again.", true);
      enableAnswers(true);
    }
  } catch (err) {
    say("Not saved (" + err.message + "). Try again.", true);
    enableAnswers(true);
  } finally {
    state.busy = false;
  }
}

function answer(judgement) {
  if (!asksFor("pairs")) {
    return;
  }
  return send(Object.assign({ judgement }, extras()));
}

function submitRanking() {
  if (isRanking() && placed().length === state.current.clips.length) {
    return send(Object.assign({ ranking: state.ranking.map((tier) => tier.slice()) }, extras()));
  }
}

// A query that asks for no order of its clips: its moments, ratings and corrections are the
// answer.
function sendExtras() {
  const fields = extras();
  if (state.current && !asksFor("pairs") && hasExtras(fields)) {
    return send(fields);
  }
}

function hasExtras(fields) {
  return Boolean(fields.moments || fields.ratings || fields.corrections);
}

// -- moments and ratings -------------------------------------------------------------------

// The moments, ratings and corrections given, as the answer carries them (only the kinds the
// query asks for).
function extras() {
  const fields = {};
  if (asksFor("moments") && state.marks.length > 0) {
    fields.moments = state.marks.map((mark) => Object.assign({}, mark));
  }
  const ratings = Object.entries(state.ratings).map(
    ([position, value]) => ({ position: Number(position), value }));
  if (asksFor("ratings") && ratings.length > 0) {
    fields.ratings = ratings;
  }
  if (asksFor("corrections") && state.corrections.length > 0) {
    fields.corrections = state.corrections.map((fix) => Object.assign({}, fix));
  }
  return fields;
}

// Number keys rate where they place no clip in a ranking; while ranking, Shift+1…5 rates.
function numbersRate() {
  return asksFor("ratings") && !isRanking();
}

// Show the controls of the kinds the query asks for, none given yet, the first clip in focus.
function prepareExtras() {
  const moments = asksFor("moments");
  const ratings = asksFor("ratings");
  const corrections = asksFor("corrections");
  const pairs = asksFor("pairs");
  const any = moments || ratings || corrections;
  $("clips").classList.toggle("focusable", any);
  state.ids.forEach((id, position) => {
    const fig = $(id).parentElement;
    fig.classList.remove("held");
    fig.querySelector(".extras").hidden = !any;
    const bar = fig.querySelector(".timeline");
    bar.hidden = !(moments || corrections);
    // Without moments to mark, a timeline picks the step a correction is for.
    bar.title = moments ? "drag to mark these steps good (Shift: bad)"
      : "press or drag to pause the clip at a step";
    bar.setAttribute("aria-label", (state.ids.length === 2 ? id : "clip " + (position + 1)) +
      (moments ? ": its timeline; drag along it to mark steps"
               : ": its timeline; press on it to pause the clip at a step"));
    fig.querySelector(".clear-marks").hidden = !(moments || corrections);
    fig.querySelector(".clear-marks").textContent = moments ? "Clear marks" : "Clear corrections";
    fig.querySelector(".clear-marks").title = "take this clip's " +
      (moments && corrections ? "marks and corrections" : moments ? "marks" : "corrections") +
      " back (c)";
    fig.querySelector(".rating").hidden = !ratings;
    fig.querySelector(".corrections").hidden = !corrections;
    if (!isRanking()) {  // a ranking's captions say their key (updateRanking)
      fig.querySelector("figcaption").textContent =
        state.ids.length === 2 ? id : "clip " + (position + 1);
    }
  });
  $("extra-answers").hidden = !any;
  $("mark-mode").hidden = !moments;
  prepareCorrections(corrections);
  $("extras-send").hidden = pairs;
  // The number keys of a pair's answers rate instead where the query asks for ratings.
  for (const button of document.querySelectorAll("#pair-answers button")) {
    const alt = button.querySelector(".alt");
    const keys = button.getAttribute("aria-keyshortcuts").split(" ");
    const taken = numbersRate() && button.dataset.judgement !== "incomparable";
    alt.hidden = taken;
    button.setAttribute("aria-keyshortcuts",
                        (taken ? [keys[0]] : [keys[0], alt.textContent]).join(" "));
  }
  showMarkMode();
  setFocus(0);
  showRatings();
  showCorrections();
  state.ids.forEach((_, position) => drawTimeline(position));
  showHelp(moments, ratings, pairs, corrections);
}

// The keys of the kinds asked for, in words; [k] is a key.
function showHelp(moments, ratings, pairs, corrections) {
  const lines = [];
  if (moments || ratings || corrections) {
    lines.push("The clip in focus has the orange frame: the one under the mouse; [Tab] moves " +
               "the focus to the next clip, [Shift]+[Tab] back.");
  }
  if (moments) {
    lines.push("Moments: while the clip in focus plays, [g] marks what you just saw good, [b] " +
               "bad. Or drag along a clip's timeline to mark exactly those steps good (hold " +
               "[Shift], or switch the button, for bad). [c] clears the marks of the clip in " +
               "focus.");
  }
  if (ratings) {
    lines.push("Ratings: " + (numbersRate() ? "[1] … [5]" : "[Shift]+[1] … [5]") +
               " rate the clip in focus (5 is best) and move the focus to the next clip; or " +
               "click its buttons.");
  }
  if (corrections) {
    lines.push(correctionsHelp(moments));
  }
  if (moments || ratings || corrections) {
    const given = [moments && "mark", ratings && "rate", corrections && "correct"]
      .filter(Boolean);
    const what = given.length > 1
      ? given.slice(0, -1).join(", ") + " and " + given[given.length - 1] : given[0];
    lines.push(pairs ? "What you " + what + " is sent with your answer." : "[Enter] sends.");
  }
  const help = $("extra-help");
  help.hidden = lines.length === 0;
  help.replaceChildren(...lines.map((line) => {
    const p = document.createElement("span");
    p.className = "line";
    for (const [i, part] of line.split(/\[(\]|[^\]]+)\]/).entries()) {
      if (i % 2 === 1) {
        const kbd = document.createElement("kbd");
        kbd.textContent = part;
        p.append(kbd);
      } else {
        p.append(part);
      }
    }
    return p;
  }));
}

function setFocus(position) {
  if (!state.current || !asksExtras() || position < 0 || position >= state.ids.length) {
    return;
  }
  state.focus = position;
  state.ids.forEach((id, p) => $(id).parentElement.classList.toggle("focus", p === position));
  if (asksFor("corrections")) {
    showCorrectionTarget();
  }
}

function addMark(mark) {
  if (!state.current || state.busy || !asksFor("moments")) {
    return;
  }
  if (state.marks.length >= MAX_MOMENTS) {
    say("That is " + MAX_MOMENTS + " marks, as many as one answer takes: clear some, or answer.",
        true);
    return;
  }
  state.marks.push(mark);
  drawTimeline(mark.position);
  updateSend();
}

// g or b: the clip in focus, at the step it shows now (the server credits what was seen just
// before).
function markNow(good) {
  const id = state.ids[state.focus];
  const player = state.players[id];
  if (!player || player.frame < 0) {
    return;
  }
  if (player.audio && player.audio.paused) {
    say("Play the clip first (a, d, or click it) to mark by key, or drag on its timeline.");
    return;
  }
  addMark({ position: state.focus, good, step: stepAt(player.clip, player.frame) });
}

// c, or a clip's Clear button: its marks and its corrections.
function clearMarks(position) {
  if (!state.current || state.busy) {
    return;
  }
  state.marks = state.marks.filter((mark) => mark.position !== position);
  state.corrections = state.corrections.filter((fix) => fix.position !== position);
  showCorrections();
  drawTimeline(position);
  updateSend();
}

// A click on a clip's rating button sets it (or, on the one set, takes it back); a key sets it
// and moves the focus to the next clip.
function rate(position, value, clicked) {
  if (!asksFor("ratings") || state.busy || position >= state.ids.length) {
    return;
  }
  if (clicked && state.ratings[position] === value) {
    delete state.ratings[position];
  } else {
    state.ratings[position] = value;
  }
  if (!clicked && position + 1 < state.ids.length) {
    setFocus(position + 1);
  }
  showRatings();
  updateSend();
}

function showRatings() {
  state.ids.forEach((id, position) => {
    for (const button of $(id).parentElement.querySelectorAll("button.rate")) {
      const on = state.ratings[position] === Number(button.dataset.value);
      button.classList.toggle("on", on);
      button.setAttribute("aria-pressed", String(on));
    }
  });
}

// The Send button of a query without pairs: usable once something is marked or rated.
function updateSend() {
  const fields = extras();
  $("extras-send").disabled = state.busy || !state.current || asksFor("pairs") ||
    !hasExtras(fields);
  state.ids.forEach((id, position) => {
    const button = $(id).parentElement.querySelector(".clear-marks");
    button.disabled = !state.marks.some((mark) => mark.position === position) &&
      !state.corrections.some((fix) => fix.position === position);
  });
}

function showMarkMode() {
  const button = $("mark-mode");
  button.classList.toggle("bad", state.markBad);
  button.setAttribute("aria-pressed", String(state.markBad));
  button.querySelector("b").textContent = state.markBad ? "bad" : "good";
}

// The steps a key press at `step` credits, start to end - 1 (Moment.from_press on the server).
function credited(clip, step) {
  const perSecond = Math.min(stepsOf(clip) * clip.fps / Math.max(1, clip.frames),
                             MOMENT_STEPS_PER_SECOND);
  const end = Math.max(1, step + 1 - Math.floor(REACTION_WINDOW[1] * perSecond));
  const start = Math.max(0, Math.min(end - 1, step - Math.ceil(REACTION_WINDOW[0] * perSecond)));
  return [start, end];
}

function stepUnder(bar, position, clientX) {
  const n = stepsOf(state.current.clips[position]);
  const rect = bar.getBoundingClientRect();
  return Math.max(0, Math.min(n - 1, Math.floor((clientX - rect.left) / rect.width * n)));
}

// Press on a clip's timeline and drag: the steps from the one pressed to the one let go,
// both included (a click: that one step). Where the query asks for corrections and no moments,
// the press pauses the clip at the step under it instead (dragging moves that step).
function setupTimeline(bar, position) {
  bar.addEventListener("pointerdown", (event) => {
    if (!state.current || state.busy || event.button !== 0) {
      return;
    }
    if (!asksFor("moments")) {
      if (asksFor("corrections")) {
        event.preventDefault();
        setFocus(position);
        state.scrub = position;
        bar.setPointerCapture(event.pointerId);
        seek(position, stepUnder(bar, position, event.clientX));
      }
      return;
    }
    event.preventDefault();
    setFocus(position);
    const step = stepUnder(bar, position, event.clientX);
    state.drag = { position, from: step, to: step, good: state.markBad === event.shiftKey };
    bar.setPointerCapture(event.pointerId);
    drawTimeline(position);
  });
  bar.addEventListener("pointermove", (event) => {
    if (state.scrub === position) {
      seek(position, stepUnder(bar, position, event.clientX));
      return;
    }
    const drag = state.drag;
    if (drag && drag.position === position) {
      drag.to = stepUnder(bar, position, event.clientX);
      drawTimeline(position);
    }
  });
  bar.addEventListener("pointerup", (event) => {
    if (state.scrub === position) {
      seek(position, stepUnder(bar, position, event.clientX));
      state.scrub = null;
      return;
    }
    const drag = state.drag;
    if (!drag || drag.position !== position) {
      return;
    }
    drag.to = stepUnder(bar, position, event.clientX);
    state.drag = null;
    addMark({ position, good: drag.good, start: Math.min(drag.from, drag.to),
              end: Math.max(drag.from, drag.to) + 1 });
    drawTimeline(position);
  });
  bar.addEventListener("pointercancel", () => {
    state.drag = null;
    state.scrub = null;
    drawTimeline(position);
  });
}

// A clip's timeline: its steps, the marks on it (a span solid; a key press as a tick at the
// step shown, over the steps it credits), where the clip is now (a thicker line while it is
// paused) and its corrections (a purple line under a triangle at each step corrected).
function drawTimeline(position) {
  const id = state.ids[position];
  const bar = id && $(id + "-timeline");
  const player = state.players[id];
  if (!bar || !player || !state.current) {
    return;
  }
  const clip = player.clip;
  const n = stepsOf(clip);
  const w = bar.width;
  const h = bar.height;
  const x = (step) => Math.round((step / n) * w);
  const ctx = bar.getContext("2d");
  ctx.globalAlpha = 1;
  ctx.fillStyle = "#e9ecf1";
  ctx.fillRect(0, 0, w, h);
  if (n <= 120) {  // the steps, where they are wide enough to see
    ctx.fillStyle = "#d3d8e0";
    for (let step = 1; step < n; step++) {
      ctx.fillRect(x(step), h - 5, 1, 5);
    }
  }
  const span = (start, end, colour, alpha) => {
    ctx.globalAlpha = alpha;
    ctx.fillStyle = colour;
    ctx.fillRect(x(start), 0, Math.max(1, x(end) - x(start)), h);
  };
  for (const mark of state.marks) {
    if (mark.position !== position) {
      continue;
    }
    const colour = mark.good ? GOOD_COLOUR : BAD_COLOUR;
    if (mark.step === undefined) {
      span(mark.start, mark.end, colour, 0.85);
    } else {
      const [start, end] = credited(clip, mark.step);
      span(start, end, colour, 0.35);
      ctx.globalAlpha = 1;
      ctx.fillRect(x(mark.step + 0.5) - 1, 0, 3, h);
    }
  }
  const drag = state.drag;
  if (drag && drag.position === position) {
    span(Math.min(drag.from, drag.to), Math.max(drag.from, drag.to) + 1,
         drag.good ? GOOD_COLOUR : BAD_COLOUR, 0.5);
  }
  ctx.globalAlpha = 1;
  const fixed = state.corrections.filter((fix) => fix.position === position);
  ctx.fillStyle = CORRECTION_COLOUR;
  for (const fix of fixed) {
    ctx.fillRect(x(fix.step + 0.5) - 1, 0, 2, h);
  }
  if (player.frame >= 0) {
    const wide = player.held !== null ? 4 : 2;
    ctx.fillStyle = "#1d2433";
    ctx.fillRect(x(stepAt(clip, player.frame) + 0.5) - wide / 2, 0, wide, h);
  }
  ctx.fillStyle = CORRECTION_COLOUR;
  for (const fix of fixed) {  // over the playhead: a step corrected shows while paused at it
    const cx = x(fix.step + 0.5);
    ctx.beginPath();
    ctx.moveTo(cx - 6, 0);
    ctx.lineTo(cx + 6, 0);
    ctx.lineTo(cx, 9);
    ctx.closePath();
    ctx.fill();
  }
}

// Keys of moments, ratings and corrections (the query asks for them). Returns whether the key
// was used.
function onExtrasKey(event) {
  const key = event.key;
  const n = state.ids.length;
  if (key === "Tab") {
    setFocus((state.focus + (event.shiftKey ? n - 1 : 1)) % n);
    return true;
  }
  if (asksFor("corrections") && onCorrectionKey(key)) {
    return true;
  }
  if (asksFor("moments") && key in MOMENT_KEYS) {
    markNow(MOMENT_KEYS[key]);
    return true;
  }
  if ((asksFor("moments") || asksFor("corrections")) && key === CLEAR_KEY) {
    clearMarks(state.focus);
    return true;
  }
  if (asksFor("ratings")) {
    const digit = /^(?:Digit|Numpad)([1-5])$/.exec(event.code || "");
    const value = digit ? Number(digit[1]) : /^[1-5]$/.test(key) ? Number(key) : 0;
    if (value && (event.shiftKey ? true : numbersRate())) {
      rate(state.focus, value, false);
      return true;
    }
  }
  if (!asksFor("pairs") && key === "Enter") {
    sendExtras();
    return true;
  }
  return false;
}

// -- corrections ---------------------------------------------------------------------------

// Pause a clip at a frame (it shows that frame until played on).
function hold(position, frame) {
  const id = state.ids[position];
  const player = state.players[id];
  if (!player) {
    return;
  }
  player.held = Math.max(0, Math.min(player.clip.frames - 1, frame));
  if (player.audio) {
    player.audio.pause();
  }
  $(id).dataset.held = "true";
  $(id).parentElement.classList.add("held");
  showCorrectionTarget();
}

// Play a paused clip on: a silent one rejoins the clock all clips share (the pair in sync), one
// with sound goes on from where it was paused.
function resume(position) {
  const id = state.ids[position];
  const player = state.players[id];
  if (!player || player.held === null) {
    return;
  }
  const from = player.held;
  player.held = null;
  $(id).dataset.held = "false";
  $(id).parentElement.classList.remove("held");
  if (player.audio) {
    player.audio.currentTime = from / player.clip.fps;
    player.audio.play().catch((err) => say("Cannot play the sound (" + err.message + ").", true));
  }
  showCorrectionTarget();
}

function togglePause(position) {
  const player = state.players[state.ids[position]];
  if (!player || player.frame < 0) {
    return;
  }
  if (player.held === null) {
    hold(position, player.frame);
  } else {
    resume(position);
  }
}

// , and .: the clip in focus one frame back or on, paused there.
function stepFrame(position, delta) {
  const player = state.players[state.ids[position]];
  if (!player || player.frame < 0) {
    return;
  }
  hold(position, (player.held === null ? player.frame : player.held) + delta);
}

// A press on a timeline (without moments to mark): the clip paused at that step.
function seek(position, step) {
  const player = state.players[state.ids[position]];
  if (player) {
    hold(position, frameOf(player.clip, step));
  }
}

// The action the clip in focus should have taken at the step it shows (paused there, if it
// played): {action} or {dimension, direction}. One correction per step (per dimension, for a
// continuous action): a second one replaces the first.
function correct(change) {
  const actions = state.current && state.current.actions;
  if (!actions || state.busy || !asksFor("corrections")) {
    return;
  }
  const position = state.focus;
  const player = state.players[state.ids[position]];
  if (!player || player.frame < 0) {
    return;
  }
  if (player.held === null) {
    hold(position, player.frame);
  }
  const fix = Object.assign({ position, step: stepAt(player.clip, player.held) }, change);
  const same = (other) => other.position === fix.position && other.step === fix.step &&
    (fix.action !== undefined || other.dimension === fix.dimension);
  const others = state.corrections.filter((other) => !same(other));
  if (others.length >= MAX_CORRECTIONS) {
    say("That is " + MAX_CORRECTIONS + " corrections, as many as one answer takes: take some " +
        "back, or answer.", true);
    return;
  }
  state.corrections = others.concat([fix]);
  showCorrections();
  drawTimeline(position);
  updateSend();
}

// z: the last correction made to the clip in focus, taken back.
function takeBackCorrection(position) {
  const mine = state.corrections.filter((fix) => fix.position === position);
  if (mine.length > 0 && !state.busy) {
    removeCorrection(mine[mine.length - 1]);
  }
}

function removeCorrection(fix) {
  state.corrections = state.corrections.filter((other) => other !== fix);
  showCorrections();
  drawTimeline(fix.position);
  updateSend();
}

function pickDimension(dimension) {
  const actions = state.current && state.current.actions;
  if (actions && actions.kind === "continuous") {
    const n = actions.names.length;
    state.dimension = ((dimension % n) + n) % n;
    showChoices();
  }
}

// What a correction says, in words: "NOOP", "more bthigh".
function correctionWords(fix) {
  const names = state.current.actions.names;
  if (fix.action !== undefined) {
    return names[fix.action];
  }
  return (fix.direction > 0 ? "more " : "less ") + names[fix.dimension];
}

// The keys of corrections. Returns whether the key was used.
function onCorrectionKey(key) {
  const actions = state.current.actions;
  const position = state.focus;
  if (PAUSE_KEYS.includes(key)) {
    togglePause(position);
  } else if (key in FRAME_KEYS) {
    stepFrame(position, FRAME_KEYS[key]);
  } else if (key === TAKE_BACK_KEY) {
    takeBackCorrection(position);
  } else if (!actions) {
    return false;
  } else if (actions.kind === "discrete" && key.length === 1 &&
             CORRECTION_KEYS.includes(key) &&
             CORRECTION_KEYS.indexOf(key) < actions.names.length) {
    correct({ action: CORRECTION_KEYS.indexOf(key) });
  } else if (actions.kind === "continuous" && key in DIMENSION_KEYS) {
    pickDimension(state.dimension + DIMENSION_KEYS[key]);
  } else if (actions.kind === "continuous" && key in DIRECTION_KEYS &&
             !(key === "=" && isRanking())) {
    correct({ dimension: state.dimension, direction: DIRECTION_KEYS[key] });
  } else {
    return false;
  }
  return true;
}

// The corrections panel of a query that asks for them: the run's actions (discrete: one button
// each, with its key) or the dimensions of its action (continuous: less and more of each).
function prepareCorrections(on) {
  $("correct-panel").hidden = !on;
  if (!on) {
    return;
  }
  const actions = state.current.actions;
  if (actions && actions.kind === "continuous" && state.dimension >= actions.names.length) {
    state.dimension = 0;
  }
  const choices = $("correct-choices");
  if (!actions || actions.names.length === 0) {
    choices.replaceChildren("This run's actions are not known: no correction can be made.");
    return;
  }
  const button = (className, content, title, onClick) => {
    const b = document.createElement("button");
    b.type = "button";
    b.className = className;
    b.append(...content);
    b.title = title;
    b.addEventListener("click", (event) => {
      onClick();
      b.blur();  // Space and Enter stay the page's keys
      event.stopPropagation();
    });
    return b;
  };
  const kbd = (key) => {
    const k = document.createElement("kbd");
    k.textContent = key;
    return k;
  };
  if (actions.kind === "discrete") {
    choices.replaceChildren(...actions.names.map((name, action) => {
      const key = CORRECTION_KEYS[action];
      const b = button("choice", key ? [kbd(key), " " + name] : [name],
                       "it should have done " + name + " here" + (key ? " (" + key + ")" : ""),
                       () => correct({ action }));
      b.dataset.action = String(action);
      if (key) {
        b.setAttribute("aria-keyshortcuts", key);
      }
      return b;
    }));
  } else {
    choices.replaceChildren(...actions.names.map((name, dimension) => {
      const group = document.createElement("span");
      group.className = "dimension";
      group.dataset.dimension = String(dimension);
      group.setAttribute("role", "group");
      group.setAttribute("aria-label", name);
      const pick = (direction) => () => {
        pickDimension(dimension);
        correct({ dimension, direction });
      };
      const less = button("less", ["−"], "less " + name + " here", pick(-1));
      const label = button("name", [name], "pick " + name + " for the keys - and +",
                           () => pickDimension(dimension));
      const more = button("more", ["+"], "more " + name + " here", pick(1));
      group.append(less, label, more);
      return group;
    }));
  }
  showChoices();
  showCorrectionTarget();
}

// The dimension - and + correct, marked.
function showChoices() {
  for (const group of $("correct-choices").querySelectorAll(".dimension")) {
    const on = Number(group.dataset.dimension) === state.dimension;
    group.classList.toggle("on", on);
    group.querySelector(".name").setAttribute("aria-pressed", String(on));
  }
}

// Which clip and step a correction made now is for.
function showCorrectionTarget() {
  const where = $("correct-where");
  const id = state.ids[state.focus];
  const player = state.players[id];
  if (!state.current || !player) {
    where.textContent = "";
    return;
  }
  const name = state.ids.length === 2 ? id : "clip " + (state.focus + 1);
  const words = player.held !== null
    ? "Correct " + name + " at step " + stepAt(player.clip, player.held) +
      " (paused): what should it have done?"
    : "Correct " + name + ": pause it at the step (k, or , and .)";
  if (where.textContent !== words) {
    where.textContent = words;
  }
  const paused = player.held !== null;
  const pause = $("correct-pause");
  pause.querySelector("span").textContent = paused ? "Play" : "Pause";
  pause.setAttribute("aria-pressed", String(paused));
}

// Each clip's corrections, by step, each with a button that takes it back.
function showCorrections() {
  state.ids.forEach((id, position) => {
    const list = $(id).parentElement.querySelector(".corrections");
    const mine = state.corrections.filter((fix) => fix.position === position)
      .sort((a, b) => a.step - b.step);
    list.replaceChildren(...mine.map((fix) => {
      const item = document.createElement("li");
      const step = document.createElement("span");
      step.className = "step";
      step.textContent = "step " + fix.step;
      const what = document.createElement("b");
      what.textContent = correctionWords(fix);
      const remove = document.createElement("button");
      remove.type = "button";
      remove.className = "remove";
      remove.textContent = "×";
      remove.title = "take this correction back";
      remove.setAttribute("aria-label", "take back: step " + fix.step + ", " +
                          correctionWords(fix));
      remove.addEventListener("click", (event) => {
        removeCorrection(fix);
        event.stopPropagation();
      });
      item.append(step, " → ", what, " ", remove);
      return item;
    }));
  });
}

// The keys of corrections, in words for the help.
function correctionsHelp(moments) {
  const actions = state.current.actions;
  const pause = "Corrections: [k] (or [Space]) pauses and plays the clip in focus, [,] and [.] " +
    "step it a frame back and on" + (moments ? "" : ", or press on its timeline") + ". ";
  let what = "";
  if (actions && actions.kind === "discrete") {
    const keyed = Math.min(actions.names.length, CORRECTION_KEYS.length);
    what = "At the step it shows, the key of an action (" +
      Array.from(CORRECTION_KEYS.slice(0, Math.min(keyed, 3)), (k) => "[" + k + "]").join(" ") +
      (keyed > 3 ? " …" : "") + ", on its button) says it should have done that instead. ";
  } else if (actions) {
    what = "At the step it shows, [-] says it should have done less of the dimension picked, " +
      (isRanking() ? "[+]" : "[+] (or [=])") + " more; [[] and []] pick the dimension. ";
  }
  return pause + what + "[z] takes the clip's last correction back, [c] clears its " +
    (moments ? "marks and corrections." : "corrections.");
}

function text(id, value) {
  $(id).textContent = value === null || value === undefined ? "–" : String(value);
}

async function refreshStatus() {
  let status;
  try {
    const response = await api("/api/status?labeller=" + encodeURIComponent(state.labeller));
    if (!response.ok) {
      return;
    }
    status = await response.json();
  } catch (err) {
    return;
  }
  if (status.you) {
    // An invitation link: the server knows who this is, the name is not ours to change.
    const input = $("labeller");
    input.value = status.you;
    input.readOnly = true;
    input.title = "set by your invitation link";
    state.labeller = status.you;
  }
  $("instructions").textContent = status.instructions;
  state.activeLabellers = status.active_labellers;
  text("labels", status.labels);
  text("labels-due", status.labels_due);
  text("labels-budget", status.labels_budget);
  text("your-labels", status.your_labels);
  text("env-steps", status.env_steps);
  const model = status.reward_model;
  if (model && model.val_accuracy !== null && model.val_accuracy !== undefined) {
    text("accuracy", (100 * model.val_accuracy).toFixed(0) + "% (model " + model.version +
      ", " + model.n_labels + " labels)");
  } else if (model) {
    text("accuracy", "model " + model.version + ", not measured yet");
  }
  showLabellers(status.labellers || []);
  const clip = status.policy_clip;
  if (clip && clip.segment_id !== state.policySegment) {
    try {
      const image = await loadClip(clip);
      show("policy", clip, image);
      state.policySegment = clip.segment_id;
      $("policy-caption").textContent = "The agent now (step " + clip.env_step + ")";
    } catch (err) {
      // The next status poll tries again.
    }
  }
}

// Everyone who labelled this run: their count, and (with several labellers, once the reward
// model measured it) how often it agrees with them, their estimated error rate and what stands
// out in their answers (at random, flipped, always one side).
function showLabellers(rows) {
  $("labellers-box").hidden = rows.length < 2;
  const cell = (value, digits) =>
    value === null || value === undefined ? "–" : Number(value).toFixed(digits);
  $("labellers-table").tBodies[0].replaceChildren(...rows.map((row) => {
    const tr = document.createElement("tr");
    tr.classList.toggle("you", row.labeller === state.labeller);
    for (const value of [row.labeller, String(row.labels), cell(row.agreement, 2),
                         cell(row.error_rate, 2), row.flag || ""]) {
      const td = document.createElement("td");
      td.textContent = value;
      tr.append(td);
    }
    return tr;
  }));
}

// The server takes an answer back for this long after it was given (UNDO_SECONDS).
const UNDO_MS = 30000;

function showUndo(label, kept) {
  state.lastLabel = label;
  state.lastKept = kept;
  const button = $("undo");
  button.hidden = false;
  clearTimeout(state.undoTimer);
  state.undoTimer = setTimeout(() => {
    button.hidden = true;
    state.lastLabel = null;
    state.lastKept = null;
  }, UNDO_MS - 1000);
}

// What an answer marked, rated and corrected, each by its clip's segment: an answer taken back
// brings its query back with them, in whatever order its clips come.
function keptMarks(current) {
  const segment = (position) => current.clips[position].segment_id;
  const bySegment = (items) => items.map((item) =>
    Object.assign({}, item, { position: segment(item.position) }));
  return {
    query_id: current.query_id,
    marks: bySegment(state.marks),
    corrections: bySegment(state.corrections),
    ratings: Object.entries(state.ratings).map(([position, value]) =>
      [segment(Number(position)), value]),
  };
}

function restoreMarks(query) {
  const kept = state.restore;
  if (!kept || kept.query_id !== query.query_id) {
    return;
  }
  state.restore = null;
  const at = new Map(query.clips.map((clip, position) => [clip.segment_id, position]));
  const placed = (items) => items.filter((item) => at.has(item.position)).map((item) =>
    Object.assign({}, item, { position: at.get(item.position) }));
  state.marks = placed(kept.marks);
  state.corrections = placed(kept.corrections);
  for (const [segmentId, value] of kept.ratings) {
    if (at.has(segmentId)) {
      state.ratings[at.get(segmentId)] = value;
    }
  }
}

async function undo() {
  const last = state.lastLabel;
  if (!last || state.busy) {
    return;
  }
  state.busy = true;
  $("undo").hidden = true;
  state.lastLabel = null;
  const kept = state.lastKept;
  state.lastKept = null;
  try {
    const response = await api("/api/undo", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(last),
    });
    const body = await response.json().catch(() => ({}));
    if (response.ok) {
      state.answered = Math.max(0, state.answered - 1);
      say("Taken back: here are those clips again.");
      refreshStatus();
      state.busy = false;
      state.restore = kept;  // their marks, ratings and corrections come back with them
      await loadNext();  // the server leased that query to us again
      return;
    }
    say("Cannot undo: " + (body.error || response.status), true);
  } catch (err) {
    say("Cannot undo (" + err.message + ").", true);
  } finally {
    state.busy = false;
  }
}

function setupAnswers() {
  $("undo").addEventListener("click", undo);
  for (const button of document.querySelectorAll("#pair-answers button")) {
    button.addEventListener("click", () => answer(button.dataset.judgement));
  }
  $("rank-tie").addEventListener("click", () => { state.tieNext = !state.tieNext; updateRanking(); });
  $("rank-back").addEventListener("click", takeBack);
  $("rank-incomparable").addEventListener("click", () => answer("incomparable"));
  $("rank-submit").addEventListener("click", submitRanking);
  $("extras-send").addEventListener("click", sendExtras);
  $("correct-pause").addEventListener("click", (event) => {
    togglePause(state.focus);
    event.currentTarget.blur();
  });
  $("correct-back").addEventListener("click", (event) => {
    stepFrame(state.focus, -1);
    event.currentTarget.blur();
  });
  $("correct-on").addEventListener("click", (event) => {
    stepFrame(state.focus, 1);
    event.currentTarget.blur();
  });
  $("mark-mode").addEventListener("click", () => {
    state.markBad = !state.markBad;
    showMarkMode();
  });
  document.addEventListener("keydown", (event) => {
    if (event.target instanceof HTMLInputElement || event.altKey || event.ctrlKey ||
        event.metaKey) {
      return;
    }
    if (state.current && asksExtras() && onExtrasKey(event)) {
      event.preventDefault();
      return;
    }
    if (isRanking() && onRankingKey(event.key)) {
      event.preventDefault();
      return;
    }
    if (onPlayKey(event.key)) {
      event.preventDefault();
      return;
    }
    if (event.key === "u" || event.key === "Backspace") {
      event.preventDefault();
      undo();
      return;
    }
    const judgement = asksFor("pairs") && !isRanking() && KEYS[event.key];
    if (judgement) {
      event.preventDefault();
      answer(judgement);
    }
  });
}

// Keys while ranking: 1…K place that clip next, = ties the next one with the last, Backspace
// takes the last placement back (with none placed, it undoes the previous answer), Enter sends,
// 0 or ↓ answers "can't tell". Returns whether the key was used.
function onRankingKey(key) {
  const n = state.current.clips.length;
  if (/^[1-6]$/.test(key) && Number(key) <= n) {
    place(Number(key) - 1);
  } else if (key === "=") {
    state.tieNext = state.ranking.length > 0;
    updateRanking();
  } else if (key === "Backspace") {
    if (!takeBack()) {
      undo();
    }
  } else if (key === "Enter") {
    submitRanking();
  } else if (key === "0" || key === "ArrowDown") {
    answer("incomparable");
  } else {
    return false;
  }
  return true;
}

setupLabeller();
setupAnswers();
requestAnimationFrame(tick);
refreshStatus();
setInterval(refreshStatus, STATUS_EVERY_MS);
loadNext();
