// The sound check: play the notes (a user gesture, so real browsers allow sound), then answer.
// The answers stay locked, as on the trial page, until the notes have played; while they play
// the page says so; then the answers unlock and take the focus.
(function () {
  "use strict";
  var section = document.getElementById("sound");
  var audio = document.getElementById("notes");
  var play = document.getElementById("play-notes");
  var status = document.getElementById("sound-status");
  var fieldset = document.getElementById("sound-answers");
  var answers = Array.prototype.slice.call(document.querySelectorAll("#sound .answer"));
  play.addEventListener("click", function () {
    play.disabled = true;
    section.classList.add("playing");
    status.textContent = section.dataset.textPlaying;
    var started = audio.play();
    if (started && started.catch) {
      started.catch(function () {
        play.disabled = false;
        section.classList.remove("playing");
      });
    }
  });
  audio.addEventListener("ended", function () {
    play.disabled = false;
    section.classList.remove("playing");
    answers.forEach(function (b) { b.disabled = false; });
    fieldset.classList.add("ready");
    status.textContent = section.dataset.textCount;
    fieldset.focus();
  });
})();
