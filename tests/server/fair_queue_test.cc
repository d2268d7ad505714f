#include "service/fair_queue.h"

#include <gtest/gtest.h>

#include <map>
#include <string>
#include <vector>

namespace granq::server {
namespace {

TEST(FairQueue, UsersTakeTurnsAndKeepTheirOwnOrder) {
  FairQueue q;
  for (int k = 0; k < 500; ++k) {
    std::string id = "f";  // not "f" + to_string(k): GCC 12 warns falsely (-Wrestrict) on that
    q.Push("flood", id += std::to_string(k));
  }
  q.Push("single", "s0");
  q.Push("other", "o0");
  q.Push("other", "o1");
  auto any = [](const std::string&) { return true; };
  std::vector<std::string> order;
  for (int k = 0; k < 6; ++k) order.push_back(*q.Pop(any));
  EXPECT_EQ(order, (std::vector<std::string>{"f0", "s0", "o0", "f1", "o1", "f2"}));
  EXPECT_EQ(q.Count("flood"), 497u);
  EXPECT_EQ(q.Count("single"), 0u);
}

TEST(FairQueue, UsersAtTheirRunningLimitArePassedOver) {
  FairQueue q;
  q.Push("a", "a0");
  q.Push("a", "a1");
  q.Push("b", "b0");
  auto not_a = [](const std::string& owner) { return owner != "a"; };
  EXPECT_EQ(*q.Pop(not_a), "b0");
  EXPECT_FALSE(q.Pop(not_a).has_value());
  EXPECT_EQ(*q.Pop([](const std::string&) { return true; }), "a0");
}

TEST(FairQueue, RemoveTakesAQueuedRunOut) {
  FairQueue q;
  q.Push("a", "a0");
  q.Push("b", "b0");
  EXPECT_TRUE(q.Remove("a", "a0"));
  EXPECT_FALSE(q.Remove("a", "a0"));
  EXPECT_FALSE(q.Remove("c", "x"));
  EXPECT_EQ(*q.Pop([](const std::string&) { return true; }), "b0");
  EXPECT_TRUE(q.empty());
}

bool Any(const std::string&) { return true; }

// Pops until the queue is empty.
std::vector<std::string> PopAll(FairQueue& q) {
  std::vector<std::string> order;
  while (auto run = q.Pop(Any)) order.push_back(*run);
  return order;
}

TEST(FairQueue, PushRefusesARunThatIsQueuedAlready) {
  FairQueue q;
  EXPECT_TRUE(q.Push("a", "r1"));
  EXPECT_TRUE(q.Push("a", "r2"));
  EXPECT_FALSE(q.Push("a", "r1"));
  EXPECT_FALSE(q.Push("b", "r1"));  // across owners too
  EXPECT_EQ(q.Count("a"), 2u);
  EXPECT_EQ(q.Count("b"), 0u);
  EXPECT_EQ(q.CountsByOwner(), (std::map<std::string, size_t>{{"a", 2}}));
  EXPECT_EQ(PopAll(q), (std::vector<std::string>{"r1", "r2"}));
  EXPECT_TRUE(q.empty());
}

TEST(FairQueue, ARunMayBeQueuedAgainOnceItLeftTheQueue) {
  FairQueue q;
  ASSERT_TRUE(q.Push("a", "r1"));
  ASSERT_TRUE(q.Push("a", "r2"));
  EXPECT_EQ(*q.Pop(Any), "r1");
  EXPECT_TRUE(q.Push("b", "r1"));  // popped: no longer queued
  EXPECT_TRUE(q.Remove("a", "r2"));
  EXPECT_TRUE(q.Push("a", "r2"));  // removed: no longer queued
  EXPECT_FALSE(q.Push("a", "r2"));
  EXPECT_EQ(PopAll(q), (std::vector<std::string>{"r1", "r2"}));
}

TEST(FairQueue, RemoveNeedsTheRunsOwner) {
  FairQueue q;
  ASSERT_TRUE(q.Push("a", "r1"));
  ASSERT_TRUE(q.Push("b", "r2"));
  EXPECT_FALSE(q.Remove("b", "r1"));
  EXPECT_FALSE(q.Push("b", "r1"));  // still queued, for a
  EXPECT_EQ(q.Count("a"), 1u);
  EXPECT_EQ(PopAll(q), (std::vector<std::string>{"r1", "r2"}));
}

TEST(FairQueue, PushFrontPutsTheRunFirstAndItsOwnerFirstInTurn) {
  FairQueue q;
  q.Push("a", "a0");
  q.Push("a", "a1");
  q.Push("b", "b0");
  q.Push("c", "c0");
  // a0 is taken but cannot start: a goes back to the front, a0 before a1.
  ASSERT_EQ(*q.Pop(Any), "a0");
  EXPECT_TRUE(q.PushFront("a", "a0"));
  EXPECT_EQ(q.Count("a"), 2u);
  EXPECT_EQ(PopAll(q), (std::vector<std::string>{"a0", "b0", "c0", "a1"}));
  EXPECT_TRUE(q.empty());
}

TEST(FairQueue, PushFrontForAnOwnerWithNothingQueuedGoesFirst) {
  FairQueue q;
  q.Push("b", "b0");
  q.Push("c", "c0");
  EXPECT_TRUE(q.PushFront("a", "a0"));
  EXPECT_EQ(q.CountsByOwner(), (std::map<std::string, size_t>{{"a", 1}, {"b", 1}, {"c", 1}}));
  EXPECT_EQ(PopAll(q), (std::vector<std::string>{"a0", "b0", "c0"}));
}

TEST(FairQueue, PushFrontMovesAnOwnerFromTheMiddleOfTheTurns) {
  FairQueue q;
  q.Push("a", "a0");
  q.Push("b", "b0");
  q.Push("b", "b1");
  q.Push("c", "c0");
  EXPECT_TRUE(q.PushFront("b", "b9"));
  // b is in turn once only, first; its runs keep their order behind b9.
  EXPECT_EQ(PopAll(q), (std::vector<std::string>{"b9", "a0", "c0", "b0", "b1"}));
}

TEST(FairQueue, PushFrontRefusesARunThatIsQueuedAlready) {
  FairQueue q;
  q.Push("a", "a0");
  q.Push("a", "a1");
  q.Push("b", "b0");
  EXPECT_FALSE(q.PushFront("a", "a1"));
  EXPECT_FALSE(q.PushFront("b", "a0"));
  EXPECT_FALSE(q.Push("b", "b0"));
  EXPECT_EQ(q.CountsByOwner(), (std::map<std::string, size_t>{{"a", 2}, {"b", 1}}));
  // Nothing moved: a is still first in turn, a0 before a1.
  EXPECT_EQ(PopAll(q), (std::vector<std::string>{"a0", "b0", "a1"}));
}

TEST(FairQueue, ARunPutBackIsPassedOverLikeAnyOtherWhileItsOwnerIsAtTheLimit) {
  FairQueue q;
  q.Push("a", "a0");
  q.Push("b", "b0");
  ASSERT_EQ(*q.Pop(Any), "a0");
  ASSERT_TRUE(q.PushFront("a", "a0"));
  auto not_a = [](const std::string& owner) { return owner != "a"; };
  EXPECT_EQ(*q.Pop(not_a), "b0");
  EXPECT_FALSE(q.Pop(not_a).has_value());
  EXPECT_TRUE(q.Remove("a", "a0"));
  EXPECT_TRUE(q.empty());
  EXPECT_FALSE(q.Pop(Any).has_value());
}

TEST(FairQueue, AWaitingHeadStopsThePopSoThatNoLaterRunOvertakesIt) {
  FairQueue q;
  q.Push("a", "a-wide");
  q.Push("a", "a-narrow");
  q.Push("b", "b-narrow");
  // a's first run does not fit yet: nobody starts, though b's would fit.
  const auto wide_waits = [](const std::string&, const std::string& run) {
    return run == "a-wide" ? FairQueue::Admit::kWait : FairQueue::Admit::kStart;
  };
  EXPECT_FALSE(q.Pop(wide_waits).has_value());
  EXPECT_EQ(q.CountsByOwner(), (std::map<std::string, size_t>{{"a", 2}, {"b", 1}}));
  // A user passed over (a quota) is skipped, not waited for.
  const auto a_passed = [](const std::string& owner, const std::string&) {
    return owner == "a" ? FairQueue::Admit::kPass : FairQueue::Admit::kStart;
  };
  std::string owner;
  EXPECT_EQ(*q.Pop(a_passed, &owner), "b-narrow");
  EXPECT_EQ(owner, "b");
  const auto start = [](const std::string&, const std::string&) {
    return FairQueue::Admit::kStart;
  };
  EXPECT_EQ(*q.Pop(start), "a-wide");
  EXPECT_EQ(*q.Pop(start), "a-narrow");
  EXPECT_TRUE(q.empty());
}

}  // namespace
}  // namespace granq::server
