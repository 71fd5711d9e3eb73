// The "about you" page: a question's "please answer" message goes once it is answered.
(function () {
  "use strict";
  Array.prototype.slice.call(document.querySelectorAll(".question")).forEach(function (question) {
    var field = question.querySelector("select, textarea");
    if (!field) return;
    field.addEventListener(field.tagName === "SELECT" ? "change" : "input", function () {
      if (!field.value) return;
      question.classList.remove("invalid");
      var error = question.querySelector(".error");
      if (error) error.remove();
    });
  });
})();
