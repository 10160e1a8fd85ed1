// std::vector with 64-byte (cache-line) aligned storage: the engine's per-particle and per-bond arrays,
// so that the parts of a step the threads of a team work on (whole chunks, core/contact_set.h
// kParticleChunk) never share a cache line at their boundaries.
#pragma once

#include <cstddef>
#include <new>
#include <vector>

namespace stalk {

/// Minimal 64-byte aligned allocator.
template <class T>
struct CacheAlignedAllocator {
    using value_type = T;
    CacheAlignedAllocator() = default;
    template <class U>
    CacheAlignedAllocator(const CacheAlignedAllocator<U>&) {}
    T* allocate(std::size_t n) { return static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t(64))); }
    void deallocate(T* p, std::size_t) { ::operator delete(p, std::align_val_t(64)); }
    template <class U>
    bool operator==(const CacheAlignedAllocator<U>&) const {
        return true;
    }
};

template <class T>
using AlignedVector = std::vector<T, CacheAlignedAllocator<T>>;

/// field = value, without a store when they are equal. A store of an unchanged value still takes the
/// cache line away from the other threads of a team that read it during a step: for the members thread 0
/// rewrites between steps and the per-chunk flags and sums it reads, each would cost a transfer between
/// the cores every step.
template <class T, class U>
void set_if_changed(T& field, const U& value) {
    if (!(field == value)) field = value;
}

}  // namespace stalk
