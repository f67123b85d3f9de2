// MTurk completion: post the form to {turkSubmitTo}/mturk/externalSubmit automatically.
"use strict";
window.addEventListener("load", () => {
  setTimeout(() => document.getElementById("mturk-submit").submit(), 300);
});
