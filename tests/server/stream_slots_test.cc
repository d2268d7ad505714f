// StreamSlots: the per-user and per-node limits on open telemetry streams, the messages that
// name the limit reached, 0 meaning no limit, and Slot returning its place when destroyed,
// released or moved over (never twice).
#include "service/stream_slots.h"

#include <gtest/gtest.h>

#include <atomic>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace granq::server {
namespace {

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(StreamSlots, AUserAtTheLimitIsRefusedAndOthersAreNot) {
  StreamSlots slots(2, 0);
  auto a1 = slots.Acquire("alice");
  auto a2 = slots.Acquire("alice");
  ASSERT_TRUE(a1.ok());
  ASSERT_TRUE(a2.ok());
  auto a3 = slots.Acquire("alice");
  ASSERT_FALSE(a3.ok());
  EXPECT_EQ(a3.status.code, StatusCode::kResourceExhausted);
  EXPECT_TRUE(Contains(a3.status.message, "--max-streams-per-user 2")) << a3.status.message;
  EXPECT_TRUE(Contains(a3.status.message, "alice")) << a3.status.message;
  EXPECT_EQ(slots.open(), 2);
  auto b1 = slots.Acquire("bob");
  EXPECT_TRUE(b1.ok()) << b1.status.message;
  EXPECT_EQ(slots.open(), 3);
}

TEST(StreamSlots, ADestroyedSlotReturnsItsPlace) {
  StreamSlots slots(1, 0);
  {
    auto first = slots.Acquire("alice");
    ASSERT_TRUE(first.ok());
    EXPECT_EQ(slots.open(), 1);
    EXPECT_FALSE(slots.Acquire("alice").ok());
  }
  EXPECT_EQ(slots.open(), 0);
  auto again = slots.Acquire("alice");
  EXPECT_TRUE(again.ok()) << again.status.message;
  EXPECT_EQ(slots.open(), 1);
}

TEST(StreamSlots, TheNodeLimitCountsEveryUser) {
  StreamSlots slots(0, 3);
  std::vector<StreamSlots::Slot> held;
  for (const char* user : {"alice", "bob", "carol"}) {
    auto slot = slots.Acquire(user);
    ASSERT_TRUE(slot.ok()) << user << ": " << slot.status.message;
    held.push_back(std::move(slot.value));
  }
  EXPECT_EQ(slots.open(), 3);
  auto refused = slots.Acquire("dave");
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status.code, StatusCode::kResourceExhausted);
  EXPECT_TRUE(Contains(refused.status.message, "--max-streams")) << refused.status.message;
  EXPECT_TRUE(Contains(refused.status.message, "at most 3")) << refused.status.message;
  EXPECT_FALSE(Contains(refused.status.message, "--max-streams-per-user"))
      << refused.status.message;
  held.erase(held.begin());  // alice's stream ends
  EXPECT_EQ(slots.open(), 2);
  EXPECT_TRUE(slots.Acquire("dave").ok());
}

TEST(StreamSlots, TheLimitReachedFirstIsTheOneNamed) {
  StreamSlots slots(1, 2);
  auto a = slots.Acquire("alice");
  ASSERT_TRUE(a.ok());
  const auto per_user = slots.Acquire("alice");
  ASSERT_FALSE(per_user.ok());
  EXPECT_TRUE(Contains(per_user.status.message, "--max-streams-per-user 1"))
      << per_user.status.message;
  auto b = slots.Acquire("bob");
  ASSERT_TRUE(b.ok());
  const auto total = slots.Acquire("carol");
  ASSERT_FALSE(total.ok());
  EXPECT_EQ(total.status.code, StatusCode::kResourceExhausted);
  EXPECT_TRUE(Contains(total.status.message, "at most 2")) << total.status.message;
  EXPECT_FALSE(Contains(total.status.message, "--max-streams-per-user")) << total.status.message;
  EXPECT_EQ(slots.open(), 2);  // refusals hold nothing
}

TEST(StreamSlots, ZeroMeansNoLimit) {
  StreamSlots slots(0, 0);
  std::vector<StreamSlots::Slot> held;
  for (int k = 0; k < 1000; ++k) {
    auto slot = slots.Acquire(k % 2 == 0 ? "alice" : "bob");
    ASSERT_TRUE(slot.ok()) << k << ": " << slot.status.message;
    held.push_back(std::move(slot.value));
  }
  EXPECT_EQ(slots.open(), 1000);
  held.clear();
  EXPECT_EQ(slots.open(), 0);
}

TEST(StreamSlots, AMovedSlotIsReturnedOnceByItsNewOwner) {
  StreamSlots slots(1, 0);
  auto acquired = slots.Acquire("alice");
  ASSERT_TRUE(acquired.ok());
  StreamSlots::Slot moved(std::move(acquired.value));
  {
    StreamSlots::Slot from = std::move(moved);
    EXPECT_EQ(slots.open(), 1);
  }
  // `from` returned it; the moved-from slots have nothing to return.
  EXPECT_EQ(slots.open(), 0);
  moved.Release();
  acquired.value.Release();
  EXPECT_EQ(slots.open(), 0);
  auto again = slots.Acquire("alice");
  EXPECT_TRUE(again.ok());
  EXPECT_EQ(slots.open(), 1);
}

TEST(StreamSlots, MoveAssignmentReturnsTheSlotItReplaces) {
  StreamSlots slots(1, 0);
  auto alice = slots.Acquire("alice");
  auto bob = slots.Acquire("bob");
  ASSERT_TRUE(alice.ok());
  ASSERT_TRUE(bob.ok());
  EXPECT_EQ(slots.open(), 2);
  alice.value = std::move(bob.value);  // alice's stream ends; the slot now holds bob's place
  EXPECT_EQ(slots.open(), 1);
  EXPECT_TRUE(slots.Acquire("alice").ok());
  EXPECT_FALSE(slots.Acquire("bob").ok());
  alice.value.Release();
  EXPECT_EQ(slots.open(), 0);
  EXPECT_TRUE(slots.Acquire("bob").ok());
}

TEST(StreamSlots, ReleaseReturnsThePlaceOnce) {
  StreamSlots slots(2, 0);
  auto a1 = slots.Acquire("alice");
  auto a2 = slots.Acquire("alice");
  ASSERT_TRUE(a1.ok());
  ASSERT_TRUE(a2.ok());
  a1.value.Release();
  a1.value.Release();  // a second time returns nothing more
  EXPECT_EQ(slots.open(), 1);
  auto a3 = slots.Acquire("alice");
  ASSERT_TRUE(a3.ok());
  EXPECT_FALSE(slots.Acquire("alice").ok());  // a2 and a3 are open
  StreamSlots::Slot empty;
  empty.Release();  // a default slot holds nothing
  EXPECT_EQ(slots.open(), 2);
}

TEST(StreamSlots, ConcurrentAcquiresNeverExceedTheLimit) {
  constexpr int kThreads = 8;
  StreamSlots slots(0, 10);
  std::atomic<int> granted{0};
  std::vector<std::vector<StreamSlots::Slot>> held(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < 50; ++k) {
        auto slot = slots.Acquire("user" + std::to_string(t));
        if (slot.ok()) {
          ++granted;
          held[t].push_back(std::move(slot.value));
        }
      }
    });
  }
  for (auto& thread : threads) thread.join();
  EXPECT_EQ(granted.load(), 10);
  EXPECT_EQ(slots.open(), 10);
  held.clear();
  EXPECT_EQ(slots.open(), 0);
}

}  // namespace
}  // namespace granq::server
