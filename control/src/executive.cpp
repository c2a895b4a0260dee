#include "ts/control/executive.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <ctime>
#include <stdexcept>
#include <thread>

#include "ts/core/errno_text.hpp"
#include "ts/core/monotonic.hpp"

namespace ts::control {
namespace {

void sleep_until_abs(std::int64_t t_ns) noexcept {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(t_ns / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(t_ns % 1'000'000'000);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

}  // namespace

void DurationHistogram::add(std::int64_t ns) noexcept {
  const std::int64_t us = std::max<std::int64_t>(0, ns) / 1000;
  ++bins_[static_cast<std::size_t>(std::min<std::int64_t>(us, kBins))];
  ++count_;
  max_ = std::max(max_, ns);
}

std::int64_t DurationHistogram::percentile(double q) const noexcept {
  if (count_ == 0) {
    return 0;
  }
  if (q >= 1.0) {
    return max_;
  }
  const auto rank = static_cast<std::uint64_t>(std::max(0.0, q) * static_cast<double>(count_ - 1)) + 1;
  std::uint64_t seen = 0;
  for (int i = 0; i <= kBins; ++i) {
    seen += bins_[static_cast<std::size_t>(i)];
    if (seen >= rank) {
      return i == kBins ? max_ : std::min<std::int64_t>(max_, (static_cast<std::int64_t>(i) + 1) * 1000);
    }
  }
  return max_;
}

void DurationHistogram::reset() noexcept {
  bins_.fill(0);
  count_ = 0;
  max_ = 0;
}

bool lock_process_memory(std::string& note) {
  if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
    note = "memory locked (mlockall)";
    return true;
  }
  note = std::string("mlockall refused: ") + ts::errno_text(errno).c_str() +
         " (raise memlock in /etc/security/limits.conf); page faults may add latency";
  return false;
}

ScopedFifo::ScopedFifo(int priority) {
  sched_param old{};
  if (const int r = pthread_getschedparam(pthread_self(), &old_policy_, &old); r != 0) {
    note_ = std::string("SCHED_FIFO ") + std::to_string(priority) + " not tried: " + ts::errno_text(r).c_str();
    return;
  }
  old_priority_ = old.sched_priority;
  sched_param sp{};
  sp.sched_priority = priority;
  if (const int r = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp); r != 0) {
    note_ = "SCHED_FIFO " + std::to_string(priority) + " refused (" + ts::errno_text(r).c_str() +
            "), running as before: give the user rtprio (limits.conf) or CAP_SYS_NICE";
    return;
  }
  granted_ = true;
  note_ = "SCHED_FIFO " + std::to_string(priority);
}

ScopedFifo::~ScopedFifo() {
  if (granted_) {
    sched_param sp{};
    sp.sched_priority = old_priority_;
    (void)pthread_setschedparam(pthread_self(), old_policy_, &sp);
  }
}

std::size_t Executive::add(const rates::RateGroup& group, Step step, Step deliver) {
  const std::string name(group.name);
  if (group.period_ns <= 0) {
    throw std::invalid_argument("executive: group '" + name + "' has no period");
  }
  if (!step) {
    throw std::invalid_argument("executive: group '" + name + "' has no step");
  }
  if (deliver && (group.latency_ns < 0 || group.latency_ns > group.period_ns)) {
    throw std::invalid_argument("executive: group '" + name + "': delivery latency " +
                                std::to_string(group.latency_ns) + " ns is outside 0.." +
                                std::to_string(group.period_ns) + " ns (its period)");
  }
  groups_.push_back({group, std::move(step), std::move(deliver), {}});
  return groups_.size() - 1;
}

void Executive::run_virtual(hal::VirtualClock& clock, std::int64_t duration_ns) {
  const std::int64_t start = clock.now_ns();
  const std::int64_t end = start + duration_ns;
  stop_.store(false);
  start_ns_.store(start, std::memory_order_release);
  constexpr std::int64_t kNone = -1;
  std::vector<std::int64_t> next(groups_.size());
  // Per group: the time its last cycle's result is due (kNone: nothing pending; the cycle's release
  // is that minus the latency) and that cycle's work so far (step, then delivery: one cycle's work
  // in the statistics).
  std::vector<std::int64_t> due(groups_.size(), kNone), work(groups_.size(), 0);
  for (std::size_t i = 0; i < groups_.size(); ++i) {
    next[i] = start + groups_[i].group.period_ns;
  }
  auto deliver = [&](std::size_t i) {
    Group& g = groups_[i];
    clock.sleep_until_ns(due[i]);
    const std::int64_t t0 = monotonic_ns();
    g.deliver(due[i] - g.group.latency_ns);
    g.stats.exec.add(work[i] + monotonic_ns() - t0);
    due[i] = kNone;
  };
  for (;;) {
    if (stop_.load(std::memory_order_relaxed)) {
      break;
    }
    // The earliest event: a result due (before any release at the same time: a result delivered
    // at t is there for the steps released at t), else a release; ties in the order added.
    std::size_t best_due = groups_.size();
    for (std::size_t i = 0; i < groups_.size(); ++i) {
      if (due[i] != kNone && due[i] <= end && (best_due == groups_.size() || due[i] < due[best_due])) {
        best_due = i;
      }
    }
    std::size_t best = groups_.size();
    for (std::size_t i = 0; i < groups_.size(); ++i) {
      if (next[i] <= end && (best == groups_.size() || next[i] < next[best])) {
        best = i;
      }
    }
    if (best_due != groups_.size() && (best == groups_.size() || due[best_due] <= next[best])) {
      deliver(best_due);
      continue;
    }
    if (best == groups_.size()) {
      break;
    }
    Group& g = groups_[best];
    clock.sleep_until_ns(next[best]);
    const std::int64_t t0 = monotonic_ns();
    g.step(next[best]);
    const std::int64_t step_ns = monotonic_ns() - t0;
    g.stats.jitter.add(0);
    if (g.stats.cycles > 0) {
      g.stats.period.add(g.group.period_ns);
    }
    ++g.stats.cycles;
    if (g.deliver) {  // a latency of 0 is due now: the next pass delivers it before any other release
      work[best] = step_ns;
      due[best] = next[best] + g.group.latency_ns;
    } else {
      g.stats.exec.add(step_ns);
    }
    next[best] += g.group.period_ns;
  }
  // Results still pending (the run stopped, or they fall due after its end) are not delivered;
  // their cycles' work still counts.
  for (std::size_t i = 0; i < groups_.size(); ++i) {
    if (due[i] != kNone) {
      groups_[i].stats.exec.add(work[i]);
    }
  }
  if (!stop_.load(std::memory_order_relaxed)) {
    clock.sleep_until_ns(end);  // a stopped run leaves the clock at its last event
  }
}

void Executive::run_group(Group& g, std::int64_t start_ns, std::int64_t end_ns, std::int64_t spin_ns) {
  const std::int64_t period = g.group.period_ns;
  std::int64_t next = start_ns + period;
  std::int64_t last_wake = 0;
  std::int64_t previous_done = 0;
  int burst = 0;
  while (!stop_.load(std::memory_order_relaxed) && next <= end_ns) {
    // A catch-up cycle is one whose deadline had passed when the previous cycle finished.
    burst = previous_done > next ? burst + 1 : 0;
    g.stats.max_burst = std::max(g.stats.max_burst, burst);
    std::int64_t now = monotonic_ns();
    if (now < next) {
      if (next - now > spin_ns) {
        sleep_until_abs(next - spin_ns);
      }
      while ((now = monotonic_ns()) < next) {
      }
    }
    const std::int64_t wake = now;
    g.stats.jitter.add(wake - next);
    if (last_wake != 0) {
      g.stats.period.add(wake - last_wake);
    }
    last_wake = wake;
    g.step(next);
    if (g.deliver) {
      g.deliver(next);  // in real time the result is there when the work is done
    }
    const std::int64_t done = monotonic_ns();
    previous_done = done;
    g.stats.exec.add(done - wake);
    ++g.stats.cycles;
    next += period;
    if (done >= next) {  // the next release has passed already: skip to the first one ahead
      const std::int64_t skipped = (done - next) / period + 1;
      // Only the deadlines inside the run count as missed (a stall at the end is not more periods).
      const std::int64_t in_run = next <= end_ns ? std::min(skipped, (end_ns - next) / period + 1) : 0;
      g.stats.missed += static_cast<std::uint64_t>(in_run);
      next += skipped * period;
    }
  }
}

Executive::ThreadSetup Executive::configure_thread(const rates::RateGroup& group, bool pin) {
  ThreadSetup setup;
  std::string& note = setup.note;
  note = std::string(group.name) + ": ";
  if (group.priority > 0) {
    sched_param sp{};
    sp.sched_priority = group.priority;
    const int r = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    if (r == 0) {
      setup.fifo = true;
      note += "SCHED_FIFO " + std::to_string(group.priority);
    } else {
      note += "SCHED_FIFO " + std::to_string(group.priority) + " refused (" + ts::errno_text(r).c_str() +
              "), running SCHED_OTHER: give the user rtprio (limits.conf) or CAP_SYS_NICE";
    }
  } else {
    note += "SCHED_OTHER";
    if (group.nice != 0) {
      // Linux: a thread's nice value is set through its thread id.
      const auto tid = static_cast<id_t>(syscall(SYS_gettid));
      if (setpriority(PRIO_PROCESS, tid, group.nice) == 0) {
        note += ", nice " + std::to_string(group.nice);
      } else {
        note += ", nice " + std::to_string(group.nice) + " refused (" + ts::errno_text(errno).c_str() +
                "): give the user a nice limit (limits.conf) or CAP_SYS_NICE";
      }
    }
  }
  if (pin) {
    const unsigned cpus = std::max(1u, std::thread::hardware_concurrency());
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpus - 1, &set);
    const int r = pthread_setaffinity_np(pthread_self(), sizeof set, &set);
    if (r == 0) {
      setup.pinned = true;
      note += ", pinned to CPU " + std::to_string(cpus - 1);
    } else {
      note += std::string(", CPU pinning refused (") + ts::errno_text(r).c_str() + ")";
    }
  }
  return setup;
}

namespace {

std::size_t fastest_of(const std::vector<rates::RateGroup>& groups) {
  std::size_t fastest = 0;
  for (std::size_t i = 1; i < groups.size(); ++i) {
    if (groups[i].period_ns < groups[fastest].period_ns) {
      fastest = i;
    }
  }
  return fastest;
}

bool same_group(const rates::RateGroup& a, const rates::RateGroup& b) {
  return a.name == b.name && a.period_ns == b.period_ns && a.priority == b.priority && a.nice == b.nice;
}

}  // namespace

void Executive::prepare_realtime(const std::vector<rates::RateGroup>& plan, const RealtimeOptions& options) {
  if (!parked_.empty()) {
    throw std::logic_error("Executive::prepare_realtime: threads are parked already");
  }
  const std::size_t fastest = fastest_of(plan);
  parked_plan_ = plan;
  parked_setup_.assign(plan.size(), ThreadSetup{});
  {
    const std::lock_guard<std::mutex> lock(park_mu_);
    park_released_ = false;
    park_run_ = false;
    park_ready_ = 0;
  }
  try {
    for (std::size_t k = 0; k < plan.size(); ++k) {
      parked_.emplace_back([this, k, pin = options.pin_fastest && k == fastest] {
        parked_setup_[k] = configure_thread(parked_plan_[k], pin);
        std::unique_lock<std::mutex> lock(park_mu_);
        ++park_ready_;
        park_cv_.notify_all();
        park_cv_.wait(lock, [this] { return park_released_; });
        const bool run = park_run_;
        const std::int64_t start = park_start_ns_, end = park_end_ns_, spin = park_spin_ns_;
        lock.unlock();
        if (run) {
          run_group(groups_[k], start, end, spin);
        }
      });
    }
  } catch (...) {
    cancel_parked();
    throw;
  }
  // Back once every thread has its stack and its scheduling.
  std::unique_lock<std::mutex> lock(park_mu_);
  park_cv_.wait(lock, [this] { return park_ready_ == parked_.size(); });
}

void Executive::cancel_parked() {
  {
    const std::lock_guard<std::mutex> lock(park_mu_);
    park_released_ = true;
    park_run_ = false;
  }
  park_cv_.notify_all();
  for (auto& t : parked_) {
    t.join();
  }
  parked_.clear();
}

Executive::~Executive() {
  if (!parked_.empty()) {
    cancel_parked();
  }
}

RealtimeReport Executive::run_realtime(std::int64_t duration_ns, const RealtimeOptions& options) {
  RealtimeReport report;
  const bool prepared = !parked_.empty();
  if (prepared) {
    bool same = parked_plan_.size() == groups_.size();
    for (std::size_t i = 0; same && i < groups_.size(); ++i) {
      same = same_group(parked_plan_[i], groups_[i].group);
    }
    if (!same) {
      cancel_parked();
      throw std::logic_error("Executive::run_realtime: the groups added are not the ones prepare_realtime() parked");
    }
  }
  stop_.store(false);
  if (options.lock_memory) {
    std::string note;
    report.memory_locked = lock_process_memory(note);
    report.notes.push_back(note);
  }
  std::vector<rates::RateGroup> plan;
  for (const Group& g : groups_) {
    plan.push_back(g.group);
  }
  const std::size_t fastest = fastest_of(plan);
  const std::int64_t start = monotonic_ns();
  const std::int64_t end = start + duration_ns;
  start_ns_.store(start, std::memory_order_release);
  std::vector<std::thread> threads;
  std::vector<ThreadSetup> setup(groups_.size());
  if (prepared) {
    {
      const std::lock_guard<std::mutex> lock(park_mu_);
      park_start_ns_ = start;
      park_end_ns_ = end;
      park_spin_ns_ = options.spin_ns;
      park_released_ = true;
      park_run_ = true;
    }
    park_cv_.notify_all();
    threads = std::move(parked_);
    parked_.clear();
    setup = parked_setup_;
  } else {
    for (std::size_t i = 0; i < groups_.size(); ++i) {
      threads.emplace_back([this, i, start, end, fastest, &options, &setup] {
        setup[i] = configure_thread(groups_[i].group, options.pin_fastest && i == fastest);
        run_group(groups_[i], start, end, options.spin_ns);
      });
    }
  }
  for (auto& t : threads) {
    t.join();
  }
  for (const ThreadSetup& s : setup) {
    report.notes.push_back(s.note);
    report.fifo = report.fifo || s.fifo;
    report.pinned = report.pinned || s.pinned;
  }
  if (report.memory_locked) {
    munlockall();
  }
  return report;
}

}  // namespace ts::control
