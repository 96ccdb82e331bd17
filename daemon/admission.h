// Admission by measured load: how many streams the inference threads can serve, decided from what they
// measured over their last window (busy share, frames, late frames), and how many of a thread's newest
// streams to shed when it falls behind. A pure rule: the engine feeds it each thread's window once a
// second (Engine::UpdateAdmission) and acts on the decision.
//
// The rule, per decision:
// - A thread's cost per stream is busy x fps x seconds / frames: the share of a core one stream at 50
//   frames a second takes, as the thread measured it at its present load (cache misses included).
// - The room is threads x max_busy / the largest such cost, and at most min(cores x max_busy, cores x
//   max_machine_busy - what other processes use of them) / the whole daemon's CPU per stream (the
//   process's CPU time over its streams' frames: ingest, ZeroMQ and the forwarder count too); before any
//   thread has measured a stream's worth of frames, the load-time estimate stands in for it.
// - Growth is bounded: at most 2 x admitted + step streams, so that a cold daemon (or one whose threads'
//   measurements came from few streams) admits in steps that it then measures, and at most a tenth more
//   (slow_growth; slow_step at least) once a thread has a few late frames (slow_late_share): latency
//   worsens before the cores are full, so near the edge the costs overestimate the room; and at most the
//   spare streams ready plus build_step, so that a step's streams are mostly only named: a stream built
//   on the ingest thread costs page faults that make every served stream's frames late.
// - While any thread's frames are near late (more than hold_late_share of them past daemon.late_ms, half
//   the share that is late), no new stream is admitted: the line is held with a margin under the p99.
// - A thread late (more than max_late_share past daemon.late_ms) and saturated (busier than max_busy, or
//   in a daemon using more than max_busy of its cores, or on a machine whose cores are more than max_busy
//   busy with anything: a noisy neighbour) for shed_after windows in a row sheds the streams above what
//   its measured costs allow at max_busy (its newest, at least shed_share of them and at least one, never
//   its last), then waits shed_after windows before shedding again, while the backlog drains.
// - After a shedding the daemon grows back slowly: its capacity is held at what it kept (the ceiling),
//   which rises by recover_share (at least one stream) a window without lateness, until it reaches the
//   room; a thread near late again holds it.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

namespace speechmesh::daemon {

// One inference thread's last window.
struct WorkerWindow {
  bool fresh = false;        // a window closed since the previous decision
  double seconds = 1.0;      // its length
  double busy = 0.0;         // share of it spent working, 0..1
  std::int64_t frames = 0;   // frames published in it
  std::int64_t late = 0;     // of them, published more than daemon.late_ms after their input arrived
  std::int64_t streams = 0;  // the thread's streams admitted and active now
};

// The whole daemon's last second: its CPU time counts what the inference threads' busy share leaves out
// (ingest, ZeroMQ's threads, the forwarder), which on a small machine is as much again.
struct ProcessWindow {
  double cpu_cores = 0.0;      // CPU seconds the daemon used per wall second (all its threads)
  double cores = 1.0;          // cores it may run on
  double machine_share = 0.0;  // the whole machine's cores busy with anything (all processes), 0..1
};

struct AdmissionRule {
  double max_busy = 0.7;           // daemon.max_busy
  double max_machine_busy = 0.75;  // daemon.max_machine_busy: the machine's cores, with its neighbours
  double max_late_share = 0.01;    // late frames above this share: the window is late (p99 past late_ms)
  double hold_late_share = 0.005;  // above this share: no new stream (the margin under max_late_share)
  double recover_share = 0.02;     // after a shedding, the ceiling rises this share of itself a window
  std::int64_t step = 64;          // growth bound: 2 x admitted + step
  double slow_late_share = 0.001;  // above this share of late frames, growth is slow:
  double slow_growth = 0.1;        // at most this share of the admitted a window,
  std::int64_t slow_step = 8;      // or this many streams if more
  std::int64_t build_step = 32;    // and at most admitted + the spare streams ready + build_step
  int shed_after = 2;              // late and over max_busy this many windows in a row: shed
  double shed_share = 0.05;        // a shedding thread sheds at least this share of its streams
  double fps = 50.0;               // frames a second of one stream
};

// Per-thread memory between decisions.
struct AdmissionState {
  std::vector<int> late_windows;  // consecutive late and busy windows
  std::vector<int> cooldown;      // windows to wait before shedding again
  std::int64_t ceiling = -1;      // after a shedding: the streams the daemon grows back to; -1: none
};

struct AdmissionDecision {
  std::int64_t capacity = 0;       // streams admitted at once from now on
  std::int64_t room = 0;           // what the measurements (or the estimate) allow, before the growth bounds
  std::vector<std::int64_t> shed;  // per thread: how many of its newest streams to shed now
  bool late = false;               // some thread's last window was near late (nothing new is admitted)
  bool measured = false;           // the room came from the threads' measurements, not the estimate
  double cost = 0.0;               // the largest measured cost per stream (share of a core), 0 if none
  double process_cost = 0.0;       // the daemon's CPU per stream (cores), 0 if not measured
  double process_share = 0.0;      // the daemon's CPU over the cores it may use, 0..1
  double busy = 0.0;               // the busiest thread's share
  double late_share = 0.0;         // the latest thread's share of late frames
  double machine_share = 0.0;      // the machine's cores busy, 0..1 (0 if not measured)
};

AdmissionDecision DecideAdmission(const AdmissionRule& rule, std::span<const WorkerWindow> workers,
                                  const ProcessWindow& process, std::int64_t admitted, std::int64_t spares,
                                  std::int64_t estimate, std::int64_t max_streams, AdmissionState* state);

}  // namespace speechmesh::daemon
