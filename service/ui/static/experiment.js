// Follows a running experiment: polls its progress, fills in each case's row as its trial
// finishes, and reloads the page once the experiment is done (for the summary and figures).
"use strict";
(function () {
  const box = document.getElementById("progress");
  if (!box || box.dataset.status !== "running") return;
  const bar = document.getElementById("progress-bar");
  const text = document.getElementById("progress-text");
  const detail = document.getElementById("progress-detail");
  const statusBadge = document.getElementById("experiment-status");
  const periodMs = Number(box.dataset.pollMs || 1000);

  // As the server renders them: "-" for none, yes/no, two decimals.
  function shown(value) {
    if (value === null || value === undefined) return "-";
    if (typeof value === "boolean") return value ? "yes" : "no";
    if (typeof value === "number" && !Number.isInteger(value)) return value.toFixed(2);
    return String(value);
  }

  function updateCase(c) {
    const row = document.querySelector('#cases tr[data-trial-id="' + c.trial_id + '"]');
    if (!row || row.dataset.status === c.status) return;
    row.dataset.status = c.status;
    const badge = row.querySelector(".status");
    badge.className = "status " + c.status;
    badge.textContent = c.status;
    row.querySelector(".outcome").textContent = shown(c.outcome);
    row.querySelector(".converged").textContent = shown(c.converged);
    row.querySelector(".iterations").textContent = shown(c.iterations);
    row.querySelector(".error").textContent = shown(c.final_error_xy_cm);
  }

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
    (body.cases || []).forEach(updateCase);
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
