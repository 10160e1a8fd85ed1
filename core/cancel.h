// Cancelling a run from outside (the program's SIGINT/SIGTERM handler, or a library user's own flag).
//
// A laboratory test polls RunOptions::cancel about a hundred times per run (where it reports progress)
// and throws Cancelled when the flag is set; every batch of simulations passes it on unchanged once its
// threads have finished. Cancelled deliberately does not derive from std::exception: the places that
// turn a failed simulation into a data point (a blown-up trial point of a refit, a failed ensemble
// member) catch std::exception, and a cancellation must pass through them to the top.
#pragma once

#include <atomic>
#include <exception>
#include <vector>

namespace stalk {

struct Cancelled {
    const char* what() const noexcept { return "cancelled"; }
};

/// Throws Cancelled when `flag` is set (a null flag never cancels).
inline void throw_if_cancelled(const std::atomic<bool>* flag) {
    if (flag && flag->load(std::memory_order_relaxed)) throw Cancelled{};
}

/// After a parallel loop whose tasks stored what escaped them (`std::current_exception()` in a
/// catch (...)): rethrows a Cancelled first if any task was cancelled, else the lowest task's
/// exception, so what escapes does not depend on which thread ran which task.
inline void rethrow_task_errors(const std::vector<std::exception_ptr>& errors) {
    std::exception_ptr first;
    for (const std::exception_ptr& e : errors) {
        if (!e) continue;
        try {
            std::rethrow_exception(e);
        } catch (const Cancelled&) {
            throw;
        } catch (...) {
            if (!first) first = e;
        }
    }
    if (first) std::rethrow_exception(first);
}

}  // namespace stalk
