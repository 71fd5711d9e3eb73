// The trial page: play the clip on a button press (a user gesture, so browsers allow sound),
// unlock the five answers when it has ended (said aloud, focus on the answers), send the answer
// with what was measured, go on. A video that does not play can be reported (and is skipped).
(function () {
  "use strict";
  var root = document.getElementById("trial");
  if (!root) return;
  var video = document.getElementById("clip");
  var play = document.getElementById("play");
  var status = document.getElementById("status");
  var group = document.getElementById("rating");
  var problem = document.getElementById("problem");
  var problemText = document.getElementById("problem-text");
  var retry = document.getElementById("retry");
  var report = document.getElementById("report");
  var ask = document.getElementById("report-ask");
  var frame = document.getElementById("frame");
  var answers = Array.prototype.slice.call(document.querySelectorAll("#rating .answer"));
  var csrf = document.querySelector('meta[name="csrf-token"]').getAttribute("content");
  var text = root.dataset;
  var replays = parseInt(text.replays, 10) || 0;
  var plays = 0, stalls = 0, playError = "", endedAt = null, sending = false, playing = false;
  var ownSeek = false;  // the player's seek to the start is under way
  var chosen = null;

  // This trial page's reloads (the browser's navigation type), counted across the browser's
  // tabs until the answer is saved: the Back button, another tab and a hand-off between tabs
  // are not reloads (the server counts every serving itself).
  var reloadsKey = "m2p-reloads-" + text.position + "-" + text.clip;
  function countReloads() {
    var entry = window.performance && performance.getEntriesByType
      ? performance.getEntriesByType("navigation")[0] : null;
    var reloaded = !!entry && entry.type === "reload";
    try {
      var n = (parseInt(window.localStorage.getItem(reloadsKey), 10) || 0) + (reloaded ? 1 : 0);
      window.localStorage.setItem(reloadsKey, String(n));
      return n;
    } catch (error) {  // no storage (a private window in an old Safari): this load alone
      return reloaded ? 1 : 0;
    }
  }
  function reloadsNow() {  // another tab may have reloaded its copy since this one loaded
    try { return Math.max(reloads, parseInt(window.localStorage.getItem(reloadsKey), 10) || 0); } catch (error) { return reloads; }
  }
  function forgetReloads() { try { window.localStorage.removeItem(reloadsKey); } catch (error) { /* none kept */ } }
  var reloads = countReloads();

  function say(message) { status.textContent = message; }
  function alarm(message, canRetry) {  // a problem: in the alert box, not the status line
    problemText.textContent = message;
    retry.hidden = !canRetry;
    problem.hidden = !message;
  }
  function watchedSeconds() {
    var total = 0;
    for (var i = 0; i < video.played.length; i++) total += video.played.end(i) - video.played.start(i);
    return Math.round(total * 1000) / 1000;
  }
  function unlock(on) {
    answers.forEach(function (b) { b.disabled = !on || sending; });
    group.classList.toggle("ready", on && !sending);
  }

  // The box takes the clip's shape before its first frame (the study's frame size), so that
  // nothing moves when it loads or plays; a clip of another shape (an experimenter's own
  // practice video) corrects it once its size is known, before Play.
  var ratio = parseFloat(frame.dataset.ratio);
  if (ratio > 0) frame.style.setProperty("--ratio", String(ratio));
  // WebKit and Firefox lay the answers' column out taller than it is until something in it
  // changes (it did at Play: the answers moved 10-20 px): the status's text set again makes it
  // right, at the start, when the video's size or first frame arrives, and after a resize
  function settle() { if (!playing && endedAt === null) say(status.textContent); }
  settle();
  ["loadedmetadata", "loadeddata", "canplay"].forEach(function (name) {
    video.addEventListener(name, settle);
  });
  window.addEventListener("resize", settle);  // a phone turned, a window resized
  video.addEventListener("loadedmetadata", function () {
    if (!video.videoWidth || !video.videoHeight) return;
    var actual = video.videoWidth / video.videoHeight;
    if (!(ratio > 0) || Math.abs(actual / ratio - 1) > 0.01) {
      ratio = actual;
      frame.style.setProperty("--ratio", String(actual));
    }
  });
  stackHalves();

  // Side by side on a phone held upright (survey.css shows the canvases there): the clip's two
  // halves drawn into two canvases one above the other, each the screen's width, from the first
  // frame on and at every frame while it plays; the video itself plays unseen behind them.
  function stackHalves() {
    var halves = document.getElementById("halves");
    if (!halves) return;
    var divider = parseInt(halves.dataset.divider, 10) || 0;
    var canvases = halves.querySelectorAll("canvas");
    function setShape(width, height) {  // the stacked pair's box: one half's width, two heights
      frame.style.setProperty("--stacked-ratio", String(width / (2 * height)));
    }
    setShape(canvases[0].width, canvases[0].height);
    function draw() {
      if (getComputedStyle(halves).display === "none" || video.readyState < 2) return;
      var width = (video.videoWidth - divider) / 2, height = video.videoHeight;
      if (!(width > 0 && height > 0)) return;
      for (var i = 0; i < canvases.length; i++) {
        var canvas = canvases[i];
        if (canvas.width !== width || canvas.height !== height) {
          canvas.width = width; canvas.height = height; setShape(width, height);
        }
        canvas.getContext("2d").drawImage(video, i * (width + divider), 0, width, height, 0, 0, width, height);
      }
    }
    function everyFrame() { draw(); if (!video.paused && !video.ended) window.requestAnimationFrame(everyFrame); }
    video.addEventListener("playing", function () { window.requestAnimationFrame(everyFrame); });
    ["loadeddata", "seeked", "pause", "ended"].forEach(function (name) { video.addEventListener(name, draw); });
    window.addEventListener("resize", draw);  // turned upright mid-clip: the current frame at once
    draw();
  }
  play.addEventListener("click", function () {
    if (plays > replays) return;
    play.disabled = true;
    alarm("");
    // a replay starts from the beginning: a seek of the player's own, never counted as a stall
    // (Firefox answers a seek with "waiting", even one to where the clip already is)
    if (video.currentTime > 0 || video.ended) { ownSeek = true; video.currentTime = 0; }
    var started = video.play();
    plays += 1;
    if (started && started.catch) {
      started.catch(function (error) {
        playError = (error && error.name) || "play() rejected";
        plays -= 1;
        play.disabled = false;
        play.hidden = false;
        alarm(text.textBlocked, false);
      });
    }
  });
  video.addEventListener("playing", function () {
    var pressed = document.activeElement === play || document.activeElement === document.body;
    playing = true; play.hidden = true; say(text.textWatch); alarm("");
    if (pressed) group.focus();  // the hidden button's focus goes to the answers, not the page
  });
  video.addEventListener("seeked", function () { ownSeek = false; });
  video.addEventListener("waiting", function () {  // a stall: the network, not a seek of ours
    if (playing && !ownSeek && !video.seeking) { stalls += 1; say(text.textStalled); }
  });
  video.addEventListener("error", function () {  // the file cannot be played: say so, let them retry
    playError = playError || ("MediaError " + (video.error ? video.error.code : "?"));
    if (endedAt !== null) return;
    if (play.disabled && plays > 0) plays -= 1;
    playing = false;
    play.disabled = false;
    play.hidden = false;
    alarm(text.textPlayFailed, false);
  });
  video.addEventListener("ended", function () {
    playing = false;
    endedAt = performance.now();
    unlock(true);
    say(text.textChoose);  // the live region announces it
    group.focus();
    if (report) { report.classList.add("spent"); report.disabled = true; }  // it played: nothing to report (its place kept: nothing moves)
    if (ask) ask.hidden = true;
    if (plays <= replays) { play.textContent = text.textReplay; play.disabled = false; play.hidden = false; }
  });
  video.addEventListener("contextmenu", function (event) { event.preventDefault(); });

  function post(url, body) {
    return fetch(url, {
      method: "POST", credentials: "same-origin",
      headers: { "Content-Type": "application/json", "X-CSRFToken": csrf },
      body: JSON.stringify(body)
    }).then(function (response) {
      return response.json();
    });
  }
  // The server says why it refused in the answer's "kind" (see survey/web.py), not by number.
  var MOVED_ON = ["already_rated", "out_of_order"];  // answered in another tab, or skipped

  function send(rating) {
    if (sending || endedAt === null) return;
    sending = true;
    chosen = rating;
    answers.forEach(function (b) { b.classList.toggle("chosen", parseInt(b.dataset.rating, 10) === rating); });
    unlock(false);
    alarm("");
    say(text.textSaving);
    post(text.rateUrl, {
      position: parseInt(text.position, 10), clip: text.clip, rating: rating,
      response_ms: Math.round(performance.now() - endedAt), plays: plays,
      watched_s: watchedSeconds(), stalls: stalls, play_error: playError, reloads: reloadsNow()
    }).then(function (data) {
      if (data.ok) { forgetReloads(); window.location.replace(data.next); return; }
      if (MOVED_ON.indexOf(data.kind) >= 0) {  // answered already (another tab): say so, then go on
        forgetReloads();
        say(text.textAlreadyAnswered);
        window.setTimeout(function () { window.location.replace(data.next); }, 2500);
        return;
      }
      if (data.kind === "too_early" || data.kind === "clip_not_served") {  // sooner than the clip could be watched, or not all of it sent
        say("");
        alarm(text.textWatchWhole, false);
        window.setTimeout(function () {  // the cause has gone: so has the message and the choice
          sending = false;
          answers.forEach(function (b) { b.classList.remove("chosen"); });
          alarm("");
          unlock(true);
          say(text.textChoose);
        }, 1000 * (data.wait_s || 1));
        return;
      }
      if (data.kind && data.kind !== "server_error") {  // refused for good: to where the server says
        say("");
        alarm(text.textFailed, false);
        window.setTimeout(function () { window.location.replace(data.next || window.location.href); }, 2500);
        return;
      }
      throw new Error(data.error || "refused");  // the server failed: the answer can be sent again
    }).catch(function () {
      sending = false;
      unlock(true);
      say("");
      alarm(text.textFailed, true);
    });
  }
  retry.addEventListener("click", function () { if (chosen !== null) send(chosen); });
  answers.forEach(function (button) {
    button.addEventListener("click", function () { send(parseInt(button.dataset.rating, 10)); });
  });
  document.addEventListener("keydown", function (event) {
    if (event.key >= "1" && event.key <= "5" && endedAt !== null) send(parseInt(event.key, 10));
  });

  if (report) {
    report.addEventListener("click", function () {  // first: are you sure? (it skips the clip)
      if (sending) return;
      ask.hidden = false;
      document.getElementById("report-yes").focus();
    });
    document.getElementById("report-no").addEventListener("click", function () {
      ask.hidden = true;
      report.focus();
    });
    document.getElementById("report-yes").addEventListener("click", function () {
      if (sending) return;
      sending = true;
      ask.hidden = true;
      report.disabled = true;
      unlock(false);
      var error = video.error ? video.error.code : "";
      post(text.reportUrl, {
        position: parseInt(text.position, 10), clip: text.clip,
        details: "readyState " + video.readyState + "; networkState " + video.networkState +
          "; error " + error + "; played " + watchedSeconds() + " s; " + (playError || "no play error")
      }).then(function (data) {
        if (data.ok || MOVED_ON.indexOf(data.kind) >= 0) {  // skipped (or moved on elsewhere)
          video.pause();
          alarm("");
          say(data.ok ? text.textReported : text.textAlreadyAnswered);
          window.setTimeout(function () { window.location.replace(data.next); }, 1500);
          return;
        }
        sending = false;
        unlock(endedAt !== null);
        if (data.kind === "reports_used_up") {  // no reports left: the button goes
          report.hidden = true;
          alarm(text.textReportLimit, false);
          return;
        }
        report.disabled = false;
        alarm(text.textFailed, false);
      }).catch(function () {
        sending = false;
        report.disabled = false;
        unlock(endedAt !== null);
        alarm(text.textFailed, false);
      });
    });
  }
})();
