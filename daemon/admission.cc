#include "daemon/admission.h"

#include <algorithm>
#include <cmath>

namespace speechmesh::daemon {
namespace {

// Whole streams in `x`, not one fewer where x is a whole number short by a rounding error.
std::int64_t Streams(double x) { return static_cast<std::int64_t>(std::floor(x + 1e-9)); }

}  // namespace

AdmissionDecision DecideAdmission(const AdmissionRule& rule, std::span<const WorkerWindow> workers,
                                  const ProcessWindow& process, std::int64_t admitted, std::int64_t spares,
                                  std::int64_t estimate, std::int64_t max_streams, AdmissionState* state) {
  const std::size_t n = workers.size();
  // The daemon's CPU per stream: its cores used over the streams its frames make (50 a second each).
  double frames_per_s = 0.0;
  for (const WorkerWindow& w : workers) frames_per_s += static_cast<double>(w.frames) / w.seconds;
  state->late_windows.resize(n, 0);
  state->cooldown.resize(n, 0);
  AdmissionDecision d;
  d.shed.assign(n, 0);
  d.process_share = process.cores > 0.0 ? process.cpu_cores / process.cores : 0.0;
  d.machine_share = process.machine_share;
  if (process.cpu_cores > 0.0 && frames_per_s >= 0.5 * rule.fps)
    d.process_cost = process.cpu_cores * rule.fps / frames_per_s;
  // The streams the daemon's CPU allows: it may use max_busy of its cores, and the machine as a whole
  // (what the rest of the machine uses is not the daemon's to take) max_machine_busy of them.
  const double others = std::max(0.0, process.machine_share * process.cores - process.cpu_cores);
  const double process_cores =
      std::max(0.0, std::min(process.cores * rule.max_busy, process.cores * rule.max_machine_busy - others));
  const double process_room = d.process_cost > 0.0 ? process_cores / d.process_cost : 1e18;
  for (std::size_t k = 0; k < n; ++k) {
    const WorkerWindow& w = workers[k];
    d.busy = std::max(d.busy, w.busy);
    // A stream's worth of frames at least (half a window's), or the cost is the wake-ups', not the frames'.
    double cost = 0.0;
    if (w.frames > 0 && static_cast<double>(w.frames) >= 0.5 * rule.fps * w.seconds) {
      cost = w.busy * rule.fps * w.seconds / static_cast<double>(w.frames);
      d.cost = std::max(d.cost, cost);
    }
    const double late_share =
        w.frames > 0 ? static_cast<double>(w.late) / static_cast<double>(w.frames) : 0.0;
    d.late_share = std::max(d.late_share, late_share);
    const bool late = late_share > rule.max_late_share;
    d.late = d.late || late_share > rule.hold_late_share;
    if (!w.fresh) continue;  // the shed counters move once per window
    if (state->cooldown[k] > 0) --state->cooldown[k];
    const bool saturated =
        w.busy > rule.max_busy || d.process_share > rule.max_busy || d.machine_share > rule.max_busy;
    state->late_windows[k] = late && saturated ? state->late_windows[k] + 1 : 0;
    if (state->late_windows[k] >= rule.shed_after && state->cooldown[k] == 0 && cost > 0.0 && w.streams > 1) {
      const auto keep = std::max<std::int64_t>(
          1, Streams(std::min(rule.max_busy / cost, process_room / static_cast<double>(n))));
      // At least shed_share of them: lateness its costs do not explain (a neighbour) goes in steps too.
      const auto least =
          static_cast<std::int64_t>(std::ceil(rule.shed_share * static_cast<double>(w.streams)));
      d.shed[k] = std::clamp<std::int64_t>(std::max(w.streams - keep, least), 1, w.streams - 1);
      state->late_windows[k] = 0;
      state->cooldown[k] = rule.shed_after;
    }
  }
  std::int64_t room = estimate;
  if (d.cost > 0.0) {
    d.measured = true;
    room = Streams(std::min(static_cast<double>(n) * rule.max_busy / d.cost, process_room));
  }
  std::int64_t shed = 0;
  for (const std::int64_t s : d.shed) shed += s;
  // The ceiling: set at a shedding to what is kept, held while late, raised a little each calm window.
  if (shed > 0) {
    state->ceiling = std::max<std::int64_t>(0, admitted - shed);
  } else if (state->ceiling >= 0 && !d.late) {
    state->ceiling += std::max<std::int64_t>(
        1, static_cast<std::int64_t>(std::ceil(rule.recover_share * static_cast<double>(state->ceiling))));
    if (state->ceiling >= room) state->ceiling = -1;
  }
  // Doubling while no thread sees late frames; near the edge (a few late), a tenth a window, so that the
  // feedback stops the growth before a step overshoots a room the costs overestimate.
  const std::int64_t grow =
      d.late_share > rule.slow_late_share
          ? admitted + std::max<std::int64_t>(
                           rule.slow_step, static_cast<std::int64_t>(
                                               std::ceil(rule.slow_growth * static_cast<double>(admitted))))
          : 2 * admitted + rule.step;
  std::int64_t cap = std::min({room, grow, admitted + spares + rule.build_step});
  if (d.late) cap = std::min(cap, admitted);  // (after a shedding the ceiling is lower still)
  if (state->ceiling >= 0) cap = std::min(cap, state->ceiling);
  d.room = std::clamp<std::int64_t>(room, 0, max_streams);
  d.capacity = std::clamp<std::int64_t>(cap, 0, max_streams);
  return d;
}

}  // namespace speechmesh::daemon
