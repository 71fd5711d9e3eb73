// The completion code's copy button: the clipboard where the browser allows it, else the code
// selected for the participant to copy themselves.
(function () {
  "use strict";
  var button = document.getElementById("copy-code");
  if (!button) return;
  var code = document.getElementById(button.dataset.copy);
  var said = document.getElementById("copy-status");
  var copied = button.closest(".code").dataset.textCopied;
  function select() {
    var range = document.createRange();
    range.selectNodeContents(code);
    var selection = window.getSelection();
    selection.removeAllRanges();
    selection.addRange(range);
  }
  function done() { said.textContent = copied; button.classList.add("done"); }
  button.addEventListener("click", function () {
    var text = code.textContent.trim();
    if (navigator.clipboard && window.isSecureContext) {
      navigator.clipboard.writeText(text).then(done, function () {
        select();
        if (document.execCommand && document.execCommand("copy")) done();
      });
      return;
    }
    select();
    if (document.execCommand && document.execCommand("copy")) done();
  });
})();
