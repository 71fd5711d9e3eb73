// The trial page: play the clip on a button press (a user gesture, so browsers allow sound),
// unlock the five answers when it has ended, send the answer with what was measured, go on.
(function () {
  "use strict";
  var root = document.getElementById("trial");
  if (!root) return;
  var video = document.getElementById("clip");
  var play = document.getElementById("play");
  var status = document.getElementById("status");
  var answers = Array.prototype.slice.call(document.querySelectorAll("#rating .answer"));
  var csrf = document.querySelector('meta[name="csrf-token"]').getAttribute("content");
  var text = root.dataset;
  var replays = parseInt(text.replays, 10) || 0;
  var plays = 0, stalls = 0, playError = "", endedAt = null, sending = false, playing = false;

  function say(message) { status.textContent = message; }
  function watchedSeconds() {
    var total = 0;
    for (var i = 0; i < video.played.length; i++) total += video.played.end(i) - video.played.start(i);
    return Math.round(total * 1000) / 1000;
  }
  function unlock(on) { answers.forEach(function (b) { b.disabled = !on || sending; }); }

  play.addEventListener("click", function () {
    if (plays > replays) return;
    play.disabled = true;
    video.currentTime = 0;
    var started = video.play();
    plays += 1;
    if (started && started.catch) {
      started.catch(function (error) {
        playError = (error && error.name) || "play() rejected";
        plays -= 1;
        play.disabled = false;
        play.hidden = false;
        say(text.textBlocked);
      });
    }
  });
  video.addEventListener("playing", function () { playing = true; play.hidden = true; say(""); });
  video.addEventListener("waiting", function () { if (playing) { stalls += 1; say(text.textStalled); } });
  video.addEventListener("ended", function () {
    playing = false;
    endedAt = performance.now();
    say("");
    unlock(true);
    if (plays <= replays) { play.textContent = text.textReplay; play.disabled = false; play.hidden = false; }
  });
  video.addEventListener("contextmenu", function (event) { event.preventDefault(); });

  function send(rating) {
    if (sending || endedAt === null) return;
    sending = true;
    unlock(false);
    say(text.textSaving);
    var body = {
      position: parseInt(text.position, 10), clip: text.clip, rating: rating,
      response_ms: Math.round(performance.now() - endedAt), plays: plays,
      watched_s: watchedSeconds(), stalls: stalls, play_error: playError
    };
    fetch(text.rateUrl, {
      method: "POST", credentials: "same-origin",
      headers: { "Content-Type": "application/json", "X-CSRFToken": csrf },
      body: JSON.stringify(body)
    }).then(function (response) {
      return response.json().then(function (data) { return { status: response.status, data: data }; });
    }).then(function (result) {
      if (result.status === 200) { window.location.replace(result.data.next); return; }
      if (result.status === 409) {  // answered already (another tab): say so, then go on
        say(text.textAlreadyAnswered);
        window.setTimeout(function () { window.location.replace(result.data.next); }, 2500);
        return;
      }
      if (result.status === 425) {  // the server's clock: sooner than the clip could be watched
        say(text.textWatchWhole);
        window.setTimeout(function () { sending = false; unlock(true); }, 1000 * (result.data.wait_s || 1));
        return;
      }
      throw new Error(result.data.error || "refused");
    }).catch(function () {
      sending = false;
      unlock(true);
      say(text.textFailed);
    });
  }
  answers.forEach(function (button) {
    button.addEventListener("click", function () { send(parseInt(button.dataset.rating, 10)); });
  });
  document.addEventListener("keydown", function (event) {
    if (event.key >= "1" && event.key <= "5" && endedAt !== null) send(parseInt(event.key, 10));
  });
})();
