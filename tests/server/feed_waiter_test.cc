// FeedWaiter: Notify wakes exactly the waiters of one run, once each, on the waiter's own thread;
// WakeNow and WakeAll; a timeout wakes a waiter once if nothing else does; the destructor drops
// the wake-ups still registered without calling them.
#include "service/feed_waiter.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace granq::server {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

constexpr milliseconds kLong(60000);  // a timeout no test waits out

// "w3", without operator+ (whose inlining GCC 12 warns about).
std::string Numbered(std::string prefix, int k) {
  prefix += std::to_string(k);
  return prefix;
}

// Counts the calls of the wake-ups it makes, per name, and where they ran.
class Wakes {
 public:
  std::function<void()> Make(const std::string& name) {
    return [this, name] {
      std::lock_guard lock(mutex_);
      ++count_[name];
      threads_.push_back(std::this_thread::get_id());
      changed_.notify_all();
    };
  }
  int Count(const std::string& name) {
    std::lock_guard lock(mutex_);
    return count_[name];
  }
  // Waits up to 3 s for `name` to have been called at least `n` times.
  bool WaitFor(const std::string& name, int n) {
    std::unique_lock lock(mutex_);
    return changed_.wait_for(lock, std::chrono::seconds(3), [&] { return count_[name] >= n; });
  }
  std::vector<std::thread::id> threads() {
    std::lock_guard lock(mutex_);
    return threads_;
  }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  std::map<std::string, int> count_;
  std::vector<std::thread::id> threads_;
};

// Every wake-up registered before this has run when it returns true: the wake-ups of one
// FeedWaiter run one after another, in the order they became due.
bool Settle(FeedWaiter& waiter, Wakes& wakes) {
  static int round = 0;
  const std::string name = Numbered("settle", ++round);
  waiter.Wait(name, kLong, wakes.Make(name));
  waiter.Notify(name);
  return wakes.WaitFor(name, 1);
}

TEST(FeedWaiter, NotifyWakesEveryWaiterOfTheRunOnceAndNoOther) {
  Wakes wakes;
  FeedWaiter waiter;
  waiter.Wait("r1", kLong, wakes.Make("r1 first"));
  waiter.Wait("r1", kLong, wakes.Make("r1 second"));
  waiter.Wait("r2", kLong, wakes.Make("r2"));
  EXPECT_EQ(waiter.waiting(), 3u);
  waiter.Notify("r1");
  ASSERT_TRUE(wakes.WaitFor("r1 first", 1));
  ASSERT_TRUE(wakes.WaitFor("r1 second", 1));
  EXPECT_EQ(waiter.waiting(), 1u);
  waiter.Notify("r1");           // nobody waits for r1 any more
  waiter.Notify("no such run");  // nor for this one
  ASSERT_TRUE(Settle(waiter, wakes));
  EXPECT_EQ(wakes.Count("r1 first"), 1);
  EXPECT_EQ(wakes.Count("r1 second"), 1);
  EXPECT_EQ(wakes.Count("r2"), 0);
  EXPECT_EQ(waiter.waiting(), 1u);
  waiter.Notify("r2");
  ASSERT_TRUE(wakes.WaitFor("r2", 1));
  EXPECT_EQ(waiter.waiting(), 0u);
}

TEST(FeedWaiter, WakeUpsRunOnTheWaitersThreadNotTheNotifier) {
  FeedWaiter waiter;
  std::promise<void> notify_returned;
  std::shared_future<void> returned = notify_returned.get_future().share();
  std::promise<bool> saw_return;
  std::promise<std::thread::id> ran_on;
  waiter.Wait("r1", kLong, [&] {
    ran_on.set_value(std::this_thread::get_id());
    // Had Notify called this itself, it could not have returned yet.
    saw_return.set_value(returned.wait_for(std::chrono::seconds(2)) == std::future_status::ready);
  });
  waiter.Notify("r1");
  notify_returned.set_value();
  auto saw = saw_return.get_future();
  auto thread = ran_on.get_future();
  ASSERT_EQ(saw.wait_for(std::chrono::seconds(5)), std::future_status::ready);
  EXPECT_TRUE(saw.get());
  EXPECT_NE(thread.get(), std::this_thread::get_id());
}

TEST(FeedWaiter, AWaiterMayWaitAgainFromItsWakeUp) {
  Wakes wakes;
  FeedWaiter waiter;
  std::atomic<int> calls{0};
  std::function<void()> follow = [&] {
    if (++calls < 3) waiter.Wait("r1", kLong, follow);  // as a stream does for the next sample
    wakes.Make("follow")();
  };
  waiter.Wait("r1", kLong, follow);
  for (int k = 1; k <= 3; ++k) {
    waiter.Notify("r1");
    ASSERT_TRUE(wakes.WaitFor("follow", k)) << "notification " << k;
  }
  ASSERT_TRUE(Settle(waiter, wakes));
  EXPECT_EQ(calls.load(), 3);
  EXPECT_EQ(waiter.waiting(), 0u);
}

TEST(FeedWaiter, WakeNowWakesThatWaiterOnlyAndOnlyOnce) {
  Wakes wakes;
  FeedWaiter waiter;
  const FeedWaiter::Id a = waiter.Wait("r1", kLong, wakes.Make("a"));
  const FeedWaiter::Id b = waiter.Wait("r1", kLong, wakes.Make("b"));
  EXPECT_NE(a, b);
  waiter.WakeNow(a);
  ASSERT_TRUE(wakes.WaitFor("a", 1));
  waiter.WakeNow(a);         // woken already: harmless
  waiter.WakeNow(b + 1000);  // never registered: harmless
  waiter.Notify("r1");       // wakes b alone
  ASSERT_TRUE(wakes.WaitFor("b", 1));
  waiter.WakeNow(b);
  ASSERT_TRUE(Settle(waiter, wakes));
  EXPECT_EQ(wakes.Count("a"), 1);
  EXPECT_EQ(wakes.Count("b"), 1);
  EXPECT_EQ(waiter.waiting(), 0u);
}

TEST(FeedWaiter, WakeAllWakesEveryWaiterOnce) {
  Wakes wakes;
  FeedWaiter waiter;
  for (int k = 0; k < 10; ++k) {
    waiter.Wait(Numbered("r", k % 3), kLong, wakes.Make(Numbered("w", k)));
  }
  ASSERT_EQ(waiter.waiting(), 10u);
  waiter.WakeAll();
  for (int k = 0; k < 10; ++k) ASSERT_TRUE(wakes.WaitFor(Numbered("w", k), 1)) << k;
  EXPECT_EQ(waiter.waiting(), 0u);
  waiter.WakeAll();  // nobody left
  waiter.Notify("r0");
  ASSERT_TRUE(Settle(waiter, wakes));
  for (int k = 0; k < 10; ++k) EXPECT_EQ(wakes.Count(Numbered("w", k)), 1) << k;
  for (const auto& id : wakes.threads()) EXPECT_NE(id, std::this_thread::get_id());
}

TEST(FeedWaiter, ATimeoutWakesTheWaiterOnce) {
  Wakes wakes;
  FeedWaiter waiter;
  const auto start = Clock::now();
  std::atomic<int64_t> woken_after_ms{-1};
  waiter.Wait("queued run", milliseconds(150), [&] {
    woken_after_ms = std::chrono::duration_cast<milliseconds>(Clock::now() - start).count();
    wakes.Make("timeout")();
  });
  waiter.Wait("queued run", kLong, wakes.Make("patient"));
  ASSERT_TRUE(wakes.WaitFor("timeout", 1));
  EXPECT_GE(woken_after_ms.load(), 150);
  EXPECT_LT(woken_after_ms.load(), 2000);
  EXPECT_EQ(waiter.waiting(), 1u);  // the other waiter's timeout is far off
  EXPECT_EQ(wakes.Count("patient"), 0);
  // Woken: a notification does not call it again, but wakes the other one.
  waiter.Notify("queued run");
  ASSERT_TRUE(wakes.WaitFor("patient", 1));
  ASSERT_TRUE(Settle(waiter, wakes));
  EXPECT_EQ(wakes.Count("timeout"), 1);
}

TEST(FeedWaiter, ANotifiedWaiterIsNotWokenAgainByItsTimeout) {
  Wakes wakes;
  FeedWaiter waiter;
  waiter.Wait("r1", milliseconds(100), wakes.Make("short"));
  waiter.Notify("r1");
  ASSERT_TRUE(wakes.WaitFor("short", 1));
  // Let the deadline pass, then let a later, shorter one fire after it.
  std::this_thread::sleep_for(milliseconds(150));
  waiter.Wait("r2", milliseconds(10), wakes.Make("later"));
  ASSERT_TRUE(wakes.WaitFor("later", 1));
  EXPECT_EQ(wakes.Count("short"), 1);
  EXPECT_EQ(waiter.waiting(), 0u);
}

TEST(FeedWaiter, TimeoutsFireInDeadlineOrderWhateverTheOrderOfRegistration) {
  FeedWaiter waiter;
  std::mutex mutex;
  std::vector<int> order;
  std::promise<void> all_done;
  auto wake = [&](int k) {
    return [&, k] {
      std::lock_guard lock(mutex);
      order.push_back(k);
      if (order.size() == 3) all_done.set_value();
    };
  };
  waiter.Wait("r", milliseconds(240), wake(3));
  waiter.Wait("r", milliseconds(80), wake(1));
  waiter.Wait("r", milliseconds(160), wake(2));
  ASSERT_EQ(all_done.get_future().wait_for(std::chrono::seconds(3)), std::future_status::ready);
  std::lock_guard lock(mutex);
  EXPECT_EQ(order, (std::vector<int>{1, 2, 3}));
}

TEST(FeedWaiter, DestructorDropsTheRemainingWakeUpsWithoutCallingThem) {
  std::atomic<int> called{0};
  auto token = std::make_shared<int>(0);
  std::weak_ptr<int> watch = token;
  auto waiter = std::make_unique<FeedWaiter>();
  for (int k = 0; k < 5; ++k) {
    waiter->Wait(Numbered("r", k), kLong, [&called, token] { ++called; });
  }
  token.reset();
  ASSERT_FALSE(watch.expired());  // the wake-ups hold it
  EXPECT_EQ(waiter->waiting(), 5u);
  const auto start = Clock::now();
  waiter.reset();
  EXPECT_LT(Clock::now() - start, milliseconds(2000));  // no timeout waited out
  EXPECT_EQ(called.load(), 0);
  EXPECT_TRUE(watch.expired());  // dropped, not kept
}

}  // namespace
}  // namespace granq::server
