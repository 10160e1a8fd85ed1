// Barrier for the threads of one OpenMP parallel region (Simulation::step runs a step as one region).
// A spin on a generation counter: an OpenMP barrier costs a system call on some virtual machines
// (measured on the 2-core development machine: `#pragma omp barrier` 1.4 us, a cache-line round trip
// between the cores 0.5 us). Yields after a while, so an oversubscribed run still makes progress.
#pragma once

#include <atomic>
#include <thread>

namespace stalk {

class TeamBarrier {
   public:
    TeamBarrier() = default;
    // copies (of an object that holds one) start with a fresh barrier: it is only used inside a region
    TeamBarrier(const TeamBarrier&) {}
    TeamBarrier& operator=(const TeamBarrier&) { return *this; }
    /// Wait until all n_threads threads of the team have arrived (returns at once for a lone thread).
    void wait(unsigned n_threads) {
        if (n_threads <= 1) return;
        const unsigned g = generation_.load(std::memory_order_acquire);
        if (count_.fetch_add(1, std::memory_order_acq_rel) + 1 == n_threads) {
            count_.store(0, std::memory_order_relaxed);
            generation_.store(g + 1, std::memory_order_release);
            return;
        }
        for (unsigned spins = 0; generation_.load(std::memory_order_acquire) == g; ++spins) {
            if (spins < 4096) {
#if defined(__x86_64__) || defined(__i386__)
                __builtin_ia32_pause();
#endif
            } else {
                std::this_thread::yield();
            }
        }
    }

   private:
    alignas(64) std::atomic<unsigned> count_{0};
    alignas(64) std::atomic<unsigned> generation_{0};
};

}  // namespace stalk
