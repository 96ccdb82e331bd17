// The admission rule (daemon/admission.h) against hand-computed decisions: the default rule (max_busy
// 0.7, 1 % late frames, held at 0.5 %, step 64, shedding after 2 windows, growing back 2 % a window) at
// 50 frames a second, one-second windows.
#include "daemon/admission.h"

#include <gtest/gtest.h>

namespace speechmesh::daemon {
namespace {

WorkerWindow Window(double busy, std::int64_t frames, std::int64_t late = 0, std::int64_t streams = 0) {
  WorkerWindow w;
  w.fresh = true;
  w.busy = busy;
  w.frames = frames;
  w.late = late;
  w.streams = streams;
  return w;
}

AdmissionDecision Decide(const std::vector<WorkerWindow>& w, std::int64_t admitted, std::int64_t estimate,
                         AdmissionState* state = nullptr, std::int64_t max_streams = 4096,
                         ProcessWindow process = {}, std::int64_t spares = 1 << 20) {
  // (Spares without bound unless a test is about them.)
  AdmissionState local;
  return DecideAdmission(AdmissionRule{}, w, process, admitted, spares, estimate, max_streams,
                         state ? state : &local);
}

ProcessWindow Process(double cpu_cores, double cores, double machine_share = 0.0) {
  ProcessWindow p;
  p.cpu_cores = cpu_cores;
  p.cores = cores;
  p.machine_share = machine_share;
  return p;
}

TEST(Admission, AColdDaemonAdmitsTheFirstStepOfItsEstimate) {
  const auto d = Decide({Window(0.0, 0), Window(0.0, 0)}, 0, 1000);
  EXPECT_FALSE(d.measured);
  EXPECT_EQ(d.capacity, 64);                                // min(1000, 2 x 0 + 64)
  EXPECT_EQ(Decide({Window(0.0, 0)}, 0, 10).capacity, 10);  // the estimate, when smaller
}

TEST(Admission, TheRoomIsWhatTheMeasuredCostPerStreamLeavesAtMaxBusy) {
  // 50 streams (2,500 frames) at 35 % busy: 0.007 of a thread each; 0.7 / 0.007 = 100 streams.
  const auto one = Decide({Window(0.35, 2500)}, 50, 1000);
  EXPECT_TRUE(one.measured);
  EXPECT_NEAR(one.cost, 0.007, 1e-12);
  EXPECT_EQ(one.capacity, 100);
  // Two threads: the dearer one's cost (0.4 x 50 / 2,500 = 0.008) sets the room: 2 x 0.7 / 0.008 = 175,
  // whatever the estimate said.
  const auto two = Decide({Window(0.2, 2500), Window(0.4, 2500)}, 100, 3000);
  EXPECT_NEAR(two.cost, 0.008, 1e-12);
  EXPECT_EQ(two.capacity, 175);
  EXPECT_DOUBLE_EQ(two.busy, 0.4);
}

TEST(Admission, GrowthIsBoundedByTwiceTheAdmittedPlusAStep) {
  // Two streams measured cheap (0.005 each: room 140) admit at most 2 x 2 + 64 = 68 more.
  EXPECT_EQ(Decide({Window(0.01, 100)}, 2, 1000).capacity, 68);
}

TEST(Admission, GrowthIsBoundedByTheSpareStreamsReadyPlusABuildStep) {
  // Room for 100 (see above) and 2 x 50 + 64 = 164 by doubling, but 10 spares ready: 50 + 10 + 32 = 92.
  const auto d = Decide({Window(0.35, 2500)}, 50, 1000, nullptr, 4096, {}, 10);
  EXPECT_EQ(d.capacity, 92);
  EXPECT_EQ(d.room, 100);  // what the spare streams are built for
  // A cold daemon with none built yet admits the build step.
  EXPECT_EQ(Decide({Window(0.0, 0)}, 0, 1000, nullptr, 4096, {}, 0).capacity, 32);
}

TEST(Admission, TooFewFramesToMeasureLeaveTheEstimate) {
  // 24 frames (under half a stream's 50): wake-ups, not frames; the estimate (bounded by growth) stands.
  const auto d = Decide({Window(0.05, 24)}, 1, 40);
  EXPECT_FALSE(d.measured);
  EXPECT_EQ(d.capacity, 40);
}

TEST(Admission, LateFramesAdmitNoNewStream) {
  // 30 late of 2,500 is 1.2 %: the room (100) is cut to the admitted 50.
  const auto late = Decide({Window(0.35, 2500, 30)}, 50, 1000);
  EXPECT_TRUE(late.late);
  EXPECT_EQ(late.capacity, 50);
  EXPECT_NEAR(late.late_share, 0.012, 1e-12);
  // The line is held at half that share: 13 of 2,500 (0.52 %) holds it, 12 (0.48 %) does not.
  EXPECT_EQ(Decide({Window(0.35, 2500, 13)}, 50, 1000).capacity, 50);
  const auto edge = Decide({Window(0.35, 2500, 12)}, 50, 1000);
  EXPECT_FALSE(edge.late);
  EXPECT_EQ(edge.capacity, 58);  // it grows, slowly: 50 + max(8, 10 % of 50)
}

TEST(Admission, AFewLateFramesSlowTheGrowthToATenthAWindow) {
  // 500 streams at 35 % (room 0.7 / (0.35 x 50 / 25,000) = 1,000): with no late frame it may double (to
  // 1,000, the room); with 25 of 25,000 late (0.1 %, not above) too; with 26 (0.104 %), 500 + 50.
  EXPECT_EQ(Decide({Window(0.35, 25000, 0)}, 500, 5000).capacity, 1000);
  EXPECT_EQ(Decide({Window(0.35, 25000, 25)}, 500, 5000).capacity, 1000);
  EXPECT_EQ(Decide({Window(0.35, 25000, 26)}, 500, 5000).capacity, 550);
}

TEST(Admission, AThreadLateAndBusyForTwoWindowsShedsWhatItsCostCannotCarry) {
  // 500 streams that should make 25,000 frames a second; the thread, 100 % busy, made 15,000, half of
  // them late. One stream costs 1.0 x 50 / 15,000 = 1/300 of it, so it keeps 0.7 x 300 = 210.
  AdmissionState st;
  const std::vector<WorkerWindow> over = {Window(1.0, 15000, 7500, 500)};
  const auto first = Decide(over, 500, 1000, &st);
  EXPECT_EQ(first.shed, std::vector<std::int64_t>{0});  // one window is not yet a trend
  EXPECT_EQ(first.capacity, 210);                       // under the admitted 500: nothing new
  const auto second = Decide(over, 500, 1000, &st);
  EXPECT_EQ(second.shed, std::vector<std::int64_t>{290});
  // Then it waits two windows while the backlog drains: the third sheds nothing, the fourth again.
  EXPECT_EQ(Decide(over, 210, 1000, &st).shed, std::vector<std::int64_t>{0});
  EXPECT_EQ(Decide(over, 210, 1000, &st).shed, std::vector<std::int64_t>{290});
}

TEST(Admission, OnlyFreshWindowsCountTowardsShedding) {
  AdmissionState st;
  WorkerWindow w = Window(1.0, 15000, 7500, 500);
  Decide({w}, 500, 1000, &st);
  w.fresh = false;  // the same window seen again (a decision before the thread closed its next)
  EXPECT_EQ(Decide({w}, 500, 1000, &st).shed, std::vector<std::int64_t>{0});
  w.fresh = true;
  EXPECT_EQ(Decide({w}, 500, 1000, &st).shed, std::vector<std::int64_t>{290});
}

TEST(Admission, LateWithoutBeingBusyShedsNothing) {
  // A producer's burst makes frames late on an idle thread: admission waits, nothing is shed.
  AdmissionState st;
  for (int i = 0; i < 4; ++i) {
    const auto d = Decide({Window(0.3, 2500, 1000, 50)}, 50, 1000, &st);
    EXPECT_EQ(d.shed, std::vector<std::int64_t>{0});
    EXPECT_EQ(d.capacity, 50);
  }
}

TEST(Admission, ShedsOnlyTheOverloadedThreadAndNeverItsLastStream) {
  AdmissionState st;
  // Thread 0 is fine; thread 1 has one stream so dear it cannot keep up alone.
  const std::vector<WorkerWindow> w = {Window(0.2, 2500, 0, 50), Window(1.0, 30, 30, 1)};
  Decide(w, 51, 1000, &st);
  const auto d = Decide(w, 51, 1000, &st);
  EXPECT_EQ(d.shed, (std::vector<std::int64_t>{0, 0}));
  // With 3 streams there, at 1.0 x 50 / 90 each, it keeps max(1, floor(0.7 / 0.556)) = 1 and sheds 2.
  AdmissionState st3;
  const std::vector<WorkerWindow> w3 = {Window(0.2, 2500, 0, 50), Window(1.0, 90, 90, 3)};
  Decide(w3, 53, 1000, &st3);
  EXPECT_EQ(Decide(w3, 53, 1000, &st3).shed, (std::vector<std::int64_t>{0, 2}));
}

TEST(Admission, LatenessItsCostsDoNotExplainShedsFivePercent) {
  // 500 streams at 50 % busy (room 0.7 / (0.5 x 50 / 25,000) = 700), the daemon at 1.42 of 2 cores (71 %,
  // saturated; room 1.4 / (1.42 x 50 / 25,000) = 492): the costs would shed 8, but at least 5 % go: 25.
  AdmissionState st;
  const std::vector<WorkerWindow> w = {Window(0.5, 25000, 1000, 500)};
  Decide(w, 500, 1000, &st, 4096, Process(1.42, 2.0));
  EXPECT_EQ(Decide(w, 500, 1000, &st, 4096, Process(1.42, 2.0)).shed, std::vector<std::int64_t>{25});
}

TEST(Admission, TheDaemonsWholeCpuBoundsTheRoomToo) {
  // Two threads at 20 % with 500 streams each (0.2 x 50 / 25,000 = 0.0004 each: room 2 x 0.7 / 0.0004 =
  // 3,500), but the daemon used 1.0 core of 2 for 1,000 streams: 0.001 a stream, room 2 x 0.7 / 0.001 =
  // 1,400.
  const auto d =
      Decide({Window(0.2, 25000), Window(0.2, 25000)}, 1000, 5000, nullptr, 4096, Process(1.0, 2.0));
  EXPECT_NEAR(d.process_cost, 0.001, 1e-12);
  EXPECT_NEAR(d.process_share, 0.5, 1e-12);
  EXPECT_EQ(d.capacity, 1400);
}

TEST(Admission, ADaemonLateOnSaturatedCoresShedsThoughItsThreadsAreNotBusy) {
  // Its threads 40 % busy, but the daemon uses 1.9 of 2 cores (ingest, ZeroMQ) and frames are late: it
  // room for 2 x 0.7 / (1.9 x 50 / 30,000) = 442 streams, so each thread keeps 221 and sheds 279 of 500.
  AdmissionState st;
  const std::vector<WorkerWindow> w = {Window(0.4, 15000, 3000, 500), Window(0.4, 15000, 3000, 500)};
  Decide(w, 1000, 5000, &st, 4096, Process(1.9, 2.0));
  const auto d = Decide(w, 1000, 5000, &st, 4096, Process(1.9, 2.0));
  EXPECT_EQ(d.shed, (std::vector<std::int64_t>{279, 279}));
  // The same lateness with the daemon at half its cores is a producer's burst, not a load: nothing goes.
  AdmissionState calm;
  Decide(w, 1000, 5000, &calm, 4096, Process(1.0, 2.0));
  EXPECT_EQ(Decide(w, 1000, 5000, &calm, 4096, Process(1.0, 2.0)).shed, (std::vector<std::int64_t>{0, 0}));
}

TEST(Admission, ANoisyNeighbourShrinksTheRoomAndMakesLatenessShed) {
  // The threads 40 % busy and the daemon at 1.0 of 2 cores, but the machine's cores are 95 % busy: 0.9
  // cores are another process's. The daemon's 1,000 streams cost 1.0 x 50 / 30,000 = 1/600 of a core
  // each, so the room is min(2 x 0.7, 2 x 0.75 - 0.9) x 600 = 360; late for two windows, each thread
  // keeps 180.
  AdmissionState st;
  const std::vector<WorkerWindow> w = {Window(0.4, 15000, 3000, 500), Window(0.4, 15000, 3000, 500)};
  const auto first = Decide(w, 1000, 5000, &st, 4096, Process(1.0, 2.0, 0.95));
  EXPECT_EQ(first.room, 360);
  EXPECT_NEAR(first.machine_share, 0.95, 1e-12);
  const auto d = Decide(w, 1000, 5000, &st, 4096, Process(1.0, 2.0, 0.95));
  EXPECT_EQ(d.shed, (std::vector<std::int64_t>{320, 320}));
  // A smaller neighbour (the machine at 60 %, 0.2 cores another's) leaves min(1.4, 1.3) x 600 = 780 of
  // room, and the same lateness sheds nothing: the machine is not saturated.
  AdmissionState calm;
  EXPECT_EQ(Decide(w, 1000, 5000, &calm, 4096, Process(1.0, 2.0, 0.6)).room, 780);
  EXPECT_EQ(Decide(w, 1000, 5000, &calm, 4096, Process(1.0, 2.0, 0.6)).shed,
            (std::vector<std::int64_t>{0, 0}));
}

TEST(Admission, AfterASheddingTheCapacityGrowsBackTwoPercentAWindow) {
  AdmissionState st;
  const std::vector<WorkerWindow> over = {Window(1.0, 15000, 7500, 500)};
  Decide(over, 500, 1000, &st);
  EXPECT_EQ(Decide(over, 500, 1000, &st).shed, std::vector<std::int64_t>{290});
  EXPECT_EQ(st.ceiling, 210);
  // Then calm windows whose room is 0.7 / (0.2 x 50 / 10,500) = 735: the ceiling, not the room or the
  // growth bound (2 x 210 + 64), rises by ceil(2 % of it) a window: 210 + 5, then 215 + 5.
  const std::vector<WorkerWindow> calm = {Window(0.2, 10500, 0, 210)};
  const auto a = Decide(calm, 210, 1000, &st);
  EXPECT_EQ(a.room, 735);
  EXPECT_EQ(a.capacity, 215);
  EXPECT_EQ(Decide(calm, 215, 1000, &st).capacity, 220);
  // A window near late holds it where it is.
  EXPECT_EQ(Decide({Window(0.2, 10500, 100, 210)}, 220, 1000, &st).capacity, 220);
  EXPECT_EQ(st.ceiling, 220);
  // Once it reaches the room it is gone, and growth is bounded as before.
  st.ceiling = 730;
  EXPECT_EQ(Decide(calm, 730, 1000, &st).capacity, 735);
  EXPECT_EQ(st.ceiling, -1);
}

TEST(Admission, TheCapacityStaysWithinMaxStreams) {
  EXPECT_EQ(Decide({Window(0.01, 2500)}, 1000, 5000, nullptr, 256).capacity, 256);
}

}  // namespace
}  // namespace speechmesh::daemon
