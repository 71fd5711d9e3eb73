// The sound check: play the notes (a user gesture, so real browsers allow sound), then answer.
(function () {
  "use strict";
  var audio = document.getElementById("notes");
  var play = document.getElementById("play-notes");
  var answers = Array.prototype.slice.call(document.querySelectorAll("#sound .answer"));
  play.addEventListener("click", function () {
    play.disabled = true;
    var started = audio.play();
    if (started && started.catch) started.catch(function () { play.disabled = false; });
  });
  audio.addEventListener("ended", function () {
    play.disabled = false;
    answers.forEach(function (b) { b.disabled = false; });
  });
})();
