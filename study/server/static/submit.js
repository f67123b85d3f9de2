// MTurk completion: post the form to {turkSubmitTo}/mturk/externalSubmit automatically, once.
// The server marks the page data-auto only the first time it serves it, so re-opening the
// completion link shows the code without posting again.
"use strict";
window.addEventListener("load", () => {
  const form = document.getElementById("mturk-submit");
  if (form.dataset.auto) setTimeout(() => form.submit(), 300);
});
