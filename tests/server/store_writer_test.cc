// StoreWriter: tasks run in order off the posting thread, Drain waits for all of them, a failed
// task stops the writer and its error reaches the poster, and Post blocks at the bound.
#include "service/store_writer.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <stdexcept>
#include <thread>
#include <vector>

namespace granq::server {
namespace {

TEST(StoreWriter, RunsTasksInPostingOrderOnAnotherThread) {
  std::vector<int> order;
  std::thread::id ran_on;
  StoreWriter writer(4);
  for (int k = 0; k < 100; ++k) {
    writer.Post([&, k] {
      order.push_back(k);
      ran_on = std::this_thread::get_id();
    });
  }
  writer.Drain();
  ASSERT_EQ(order.size(), 100u);
  for (int k = 0; k < 100; ++k) EXPECT_EQ(order[k], k);
  EXPECT_NE(ran_on, std::this_thread::get_id());
}

TEST(StoreWriter, AFailedTaskDropsLaterTasksAndRethrowsOnThePoster) {
  std::atomic<int> after{0};
  StoreWriter writer(8);
  writer.Post([] { throw std::runtime_error("disk full"); });
  writer.Post([&] { ++after; });
  EXPECT_THROW(
      {
        try {
          writer.Drain();
        } catch (const std::runtime_error& e) {
          EXPECT_STREQ(e.what(), "disk full");
          throw;
        }
      },
      std::runtime_error);
  EXPECT_THROW(writer.Post([&] { ++after; }), std::runtime_error);
  EXPECT_EQ(after.load(), 0);
}

TEST(StoreWriter, PostBlocksWhileTheQueueIsFull) {
  std::atomic<bool> release{false};
  std::atomic<int> posted{0};
  StoreWriter writer(2);
  writer.Post([&] {
    while (!release) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  });
  std::thread poster([&] {
    for (int k = 0; k < 5; ++k) {
      writer.Post([] {});
      ++posted;
    }
  });
  // The first task holds the writer: at most 2 more fit in the queue.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_LE(posted.load(), 2);
  release = true;
  poster.join();
  writer.Drain();
  EXPECT_EQ(posted.load(), 5);
}

TEST(StoreWriter, DestructorRunsWhatWasPosted) {
  std::atomic<int> ran{0};
  {
    StoreWriter writer(4);
    for (int k = 0; k < 10; ++k) writer.Post([&] { ++ran; });
  }
  EXPECT_EQ(ran.load(), 10);
}

}  // namespace
}  // namespace granq::server
