// The process's one thread pool (core/thread_pool.hpp) in both of its modes: the strided split
// (task i always on thread i mod T, which the kernels' bit-identical results rest on), claimed
// items (each exactly once, even with a late worker of the previous job), exceptions carried back
// to the caller, and callers that nest or arrive while the pool is busy.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "odm/core/thread_pool.hpp"

namespace odm {
namespace {

// Which thread ran each task, by thread id: task i must run where task i mod T ran, the first T
// tasks on T different threads, task 0 on the caller.
TEST(ThreadPool, StridedSplitPutsTaskIOnThreadIModT) {
  for (int threads : {2, 3, 5}) {
    ThreadPool pool(threads);
    for (int run = 0; run < 200; ++run) {
      const Index tasks = 1 + (run * 37) % 23;
      const int team = int(std::min<Index>(threads, tasks));
      std::vector<std::thread::id> who(static_cast<std::size_t>(tasks));
      pool.run_strided(threads, tasks, [&](Index i) { who[std::size_t(i)] = std::this_thread::get_id(); });
      EXPECT_EQ(who[0], std::this_thread::get_id()) << "task 0 runs on the caller";
      for (Index i = 0; i < tasks; ++i) {
        ASSERT_EQ(who[std::size_t(i)], who[std::size_t(i % team)])
            << "threads " << threads << " tasks " << tasks << " task " << i;
        if (i < team && i > 0) {
          for (Index j = 0; j < i; ++j) ASSERT_NE(who[std::size_t(i)], who[std::size_t(j)]);
        }
      }
    }
  }
}

// A job may ask for fewer threads than the pool has: only that many take part.
TEST(ThreadPool, AJobUsesNoMoreThreadsThanItAsksFor) {
  ThreadPool pool(4);
  std::vector<std::thread::id> who(12);
  pool.run_strided(2, 12, [&](Index i) { who[std::size_t(i)] = std::this_thread::get_id(); });
  for (Index i = 0; i < 12; ++i) EXPECT_EQ(who[std::size_t(i)], who[std::size_t(i % 2)]);
  EXPECT_NE(who[0], who[1]);
  std::mutex m;
  std::vector<std::thread::id> seen;
  pool.run_claimed(3, 300, [&](Index) {
    std::lock_guard lock(m);
    if (std::find(seen.begin(), seen.end(), std::this_thread::get_id()) == seen.end())
      seen.push_back(std::this_thread::get_id());
  });
  EXPECT_LE(seen.size(), 3u);
}

// Item counts go up and down and the modes alternate: a worker still leaving a claimed job (the
// caller does not wait for it) must not claim items of the next one.
TEST(ThreadPool, ClaimedRunsEveryItemExactlyOnceAcrossManyRuns) {
  for (int threads : {1, 2, 3, 5}) {
    ThreadPool pool(threads);
    std::vector<int> hits(64, 0);
    for (int run = 0; run < 3000; ++run) {
      const Index items = 1 + (run * 7919) % 61;
      auto task = [&](Index i) { ++hits[std::size_t(i)]; };
      if (run % 3 == 2)
        pool.run_strided(threads, items, task);
      else
        pool.run_claimed(threads, items, task);
      for (Index i = 0; i < 64; ++i) {
        ASSERT_EQ(hits[std::size_t(i)], i < items ? 1 : 0)
            << "threads " << threads << " run " << run << " item " << i;
        hits[std::size_t(i)] = 0;
      }
    }
  }
}

TEST(ThreadPool, RefusesBadCountsByName) {
  EXPECT_THROW(ThreadPool(0), ValueError);
  ThreadPool pool(2);
  try {
    pool.run_claimed(0, 4, [](Index) {});
    FAIL() << "threads 0 accepted";
  } catch (const ValueError& e) {
    EXPECT_NE(std::string(e.what()).find("threads must be in [1, 1024], got 0"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(pool.reserve(2000), ValueError);
}

// An exception in any task, on any thread, reaches the caller after every task has run; the
// pool stays usable. Both modes, on the caller's share and on a worker's.
TEST(ThreadPool, CarriesAnExceptionBackToTheCaller) {
  ThreadPool pool(3);
  for (bool strided : {true, false}) {
    for (Index bad : {0, 1, 2, 7}) {
      std::atomic<int> ran{0};
      auto task = [&](Index i) {
        ran.fetch_add(1);
        if (i == bad) throw std::runtime_error("task " + std::to_string(i));
      };
      try {
        strided ? pool.run_strided(3, 10, task) : pool.run_claimed(3, 10, task);
        FAIL() << "no exception from task " << bad;
      } catch (const std::runtime_error& e) {
        EXPECT_EQ(std::string(e.what()), "task " + std::to_string(bad));
      }
      EXPECT_EQ(ran.load(), 10) << "every task still runs";
      std::atomic<long> sum{0};
      pool.run_claimed(3, 10, [&](Index i) { sum += i; });
      pool.run_strided(3, 10, [&](Index i) { sum += i; });
      EXPECT_EQ(sum.load(), 90) << "usable after the exception";
    }
  }
  // The type is kept, also when the job runs inline (one thread).
  EXPECT_THROW(pool.run_claimed(1, 3, [](Index) { throw ValueError("v"); }), ValueError);
}

// A task that calls the pool again runs that inner job on its own thread (no deadlock), and
// inner exceptions still arrive.
TEST(ThreadPool, NestedJobsRunInline) {
  ThreadPool pool(3);
  std::vector<std::atomic<int>> hits(6 * 5);
  pool.run_claimed(3, 6, [&](Index i) {
    pool.run_strided(3, 5, [&](Index j) { hits[std::size_t(i * 5 + j)].fetch_add(1); });
  });
  for (auto& h : hits) EXPECT_EQ(h.load(), 1);
  EXPECT_THROW(pool.run_strided(3, 4,
                                [&](Index) {
                                  pool.run_claimed(3, 2, [](Index j) {
                                    if (j == 1) throw ValueError("inner");
                                  });
                                }),
               ValueError);
}

// Callers on several threads at once: whoever finds the pool busy runs its job itself.
TEST(ThreadPool, ConcurrentCallersAllFinish) {
  ThreadPool pool(2);
  std::atomic<long> sum{0};
  std::vector<std::thread> callers;
  for (int c = 0; c < 4; ++c)
    callers.emplace_back([&, c] {
      for (int r = 0; r < 200; ++r) {
        if ((r + c) % 2)
          pool.run_strided(2, 8, [&](Index i) { sum += i; });
        else
          pool.run_claimed(2, 8, [&](Index i) { sum += i; });
      }
    });
  for (auto& t : callers) t.join();
  EXPECT_EQ(sum.load(), 4L * 200 * 28);
}

// reserve grows the pool and never shrinks it; the global pool is one object.
TEST(ThreadPool, ReserveGrowsThePool) {
  ThreadPool pool(1);
  EXPECT_EQ(pool.threads(), 1);
  pool.reserve(3);
  EXPECT_EQ(pool.threads(), 3);
  pool.reserve(2);
  EXPECT_EQ(pool.threads(), 3);
  std::vector<std::thread::id> who(3);
  pool.run_strided(3, 3, [&](Index i) { who[std::size_t(i)] = std::this_thread::get_id(); });
  EXPECT_NE(who[1], who[2]);
  EXPECT_EQ(&ThreadPool::global(), &ThreadPool::global());
}

}  // namespace
}  // namespace odm
