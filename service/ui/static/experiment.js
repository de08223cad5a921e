// Follows a running experiment: polls its progress and reloads the page once it is done.
"use strict";
(function () {
  const box = document.getElementById("progress");
  if (!box || box.dataset.status !== "running") return;
  const bar = document.getElementById("progress-bar");
  const text = document.getElementById("progress-text");
  const detail = document.getElementById("progress-detail");
  const statusBadge = document.getElementById("experiment-status");
  const periodMs = Number(box.dataset.pollMs || 1000);

  async function poll() {
    let body;
    try {
      const response = await fetch(box.dataset.url, { cache: "no-store", credentials: "same-origin" });
      if (!response.ok) throw new Error(String(response.status));
      body = await response.json();
    } catch (err) {
      detail.textContent = "(could not read the progress: " + err.message + "; retrying)";
      window.setTimeout(poll, periodMs * 3);
      return;
    }
    const p = body.progress;
    bar.max = p.total;
    bar.value = p.finished;
    box.dataset.finished = String(p.finished);
    text.textContent = p.finished + " of " + p.total + " finished";
    detail.textContent = "(done " + p.done + ", dead " + p.dead + ", leased " + p.leased + ", queued " + p.queued + ")";
    if (body.status === "done") {
      statusBadge.textContent = "done";
      window.location.reload();
      return;
    }
    window.setTimeout(poll, periodMs);
  }
  window.setTimeout(poll, periodMs);
})();
