// The team of one OpenMP parallel region that runs a step (Simulation::step, Simulation::run): its
// barrier and the parts of the work each thread takes.
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <thread>

#if defined(__x86_64__) || defined(__i386__)
#include <x86intrin.h>
#endif

namespace stalk {

/// A cheap monotonic tick count (the time-stamp counter on x86, else steady_clock nanoseconds);
/// only ratios of tick counts taken on one machine are used.
inline std::uint64_t team_ticks() {
#if defined(__x86_64__) || defined(__i386__)
    return __rdtsc();
#else
    return static_cast<std::uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count());
#endif
}

/// Barrier for the threads of one parallel region: a spin on a generation counter. An OpenMP barrier
/// costs a system call on some virtual machines (measured on the 2-core development machine:
/// `#pragma omp barrier` 1.4 us, a cache-line round trip between the cores 0.5 us). Yields after a
/// while, so an oversubscribed run still makes progress. Keeps, per thread (the first kTracked), the
/// ticks spent waiting, so that the work of a thread can be told from its waiting.
class TeamBarrier {
   public:
    static constexpr int kTracked = 64;
    TeamBarrier() = default;
    // copies (of an object that holds one) start with a fresh barrier: it is only used inside a region
    TeamBarrier(const TeamBarrier&) {}
    TeamBarrier& operator=(const TeamBarrier&) { return *this; }

    /// Wait until all n_threads threads of the team have arrived (returns at once for a lone thread).
    void wait(unsigned n_threads, int tid) {
        if (n_threads <= 1) return;
        const std::uint64_t t0 = team_ticks();
        const unsigned g = generation_.load(std::memory_order_acquire);
        if (count_.fetch_add(1, std::memory_order_acq_rel) + 1 == n_threads) {
            count_.store(0, std::memory_order_relaxed);
            generation_.store(g + 1, std::memory_order_release);
        } else {
            for (unsigned spins = 0; generation_.load(std::memory_order_acquire) == g; ++spins) pause(spins);
        }
        if (tid >= 0 && tid < kTracked) waited_[tid].ticks += team_ticks() - t0;
    }
    /// A barrier with a serial section: every thread but thread 0 arrives and waits; thread 0 waits
    /// for their arrival, runs serial() and then releases them. One crossing instead of the two of a
    /// barrier, the serial part, a barrier. serial() runs after every other thread's work before the
    /// call and before any of their work after it (the same ordering as the two barriers); its time
    /// counts as thread 0's waiting (it is not part of its share of the parallel work).
    template <class Serial>
    void serial(unsigned n_threads, int tid, Serial&& serial) {
        if (n_threads <= 1) {
            serial();
            return;
        }
        const std::uint64_t t0 = team_ticks();
        if (tid == 0) {
            const unsigned g = generation_.load(std::memory_order_relaxed);  // only thread 0 moves it now
            // acquire on the count: the arrivals' fetch_adds form one release sequence
            for (unsigned spins = 0; count_.load(std::memory_order_acquire) != n_threads - 1; ++spins) pause(spins);
            serial();
            count_.store(0, std::memory_order_relaxed);
            generation_.store(g + 1, std::memory_order_release);
        } else {
            const unsigned g = generation_.load(std::memory_order_acquire);
            count_.fetch_add(1, std::memory_order_acq_rel);
            for (unsigned spins = 0; generation_.load(std::memory_order_acquire) == g; ++spins) pause(spins);
        }
        if (tid >= 0 && tid < kTracked) waited_[tid].ticks += team_ticks() - t0;
    }
    /// Count `ticks` of thread tid as waiting: a serial section it runs while the others wait at the
    /// next barrier (that time is spent whatever the parts, so it must not shrink the thread's part).
    void exclude(int tid, std::uint64_t ticks) {
        if (tid >= 0 && tid < kTracked) waited_[tid].ticks += ticks;
    }
    /// Ticks thread tid has waited since the last call (0 for an untracked thread); resets them.
    std::uint64_t take_waited(int tid) {
        if (tid < 0 || tid >= kTracked) return 0;
        const std::uint64_t w = waited_[tid].ticks;
        waited_[tid].ticks = 0;
        return w;
    }

   private:
    static void pause(unsigned spins) {
        if (spins < 4096) {
#if defined(__x86_64__) || defined(__i386__)
            __builtin_ia32_pause();
#endif
        } else {
            std::this_thread::yield();
        }
    }
    struct alignas(64) Waited {
        std::uint64_t ticks = 0;
    };
    alignas(64) std::atomic<unsigned> count_{0};
    alignas(64) std::atomic<unsigned> generation_{0};
    Waited waited_[kTracked];
};

/// The part of a team's work that thread tid of nt takes: contiguous ranges of every per-step list
/// (bond blocks, particles, particle chunks), cut at the same fractions `bounds` (nt + 1 values from
/// 0 to 1; null: equal parts). What a unit of work computes never depends on who takes it, so the
/// results do not depend on the cuts; the ranges follow each other in the same order in every list,
/// so a thread mostly touches particles it integrates itself.
struct TeamPart {
    int tid = 0, nt = 1;
    const double* bounds = nullptr;
    std::size_t cut(int k, std::size_t n) const {
        if (k <= 0) return 0;
        if (k >= nt) return n;
        if (!bounds) return n * static_cast<std::size_t>(k) / static_cast<std::size_t>(nt);
        return std::min(n, static_cast<std::size_t>(bounds[k] * static_cast<double>(n)));
    }
    std::size_t begin(std::size_t n) const { return cut(tid, n); }
    std::size_t end(std::size_t n) const { return cut(tid + 1, n); }
};

}  // namespace stalk
