// Verlet neighbour list of spheres, built with a uniform cell grid in time linear in N.
//
// A pair (i, j), i < j, is listed when |x_i - x_j| < r_i + r_j + skin and it is not excluded (e.g.
// bonded pairs whose interaction is handled by the bond model). The list stays valid (contains every
// pair that can touch) while no particle has moved more than skin/2 since the build: needs_rebuild().
//
// Grid: cubic cells of edge >= 2 r_max + skin over the bounding box of the particles, so every listed
// pair lies in the same or an adjacent cell (27-cell stencil). If the box is very sparse (an outlier far
// away) the edge is enlarged so the number of cells stays <= 2 N + 8, which keeps memory linear.
// Particles are bucketed by a counting sort; the distance checks run in parallel (OpenMP) over blocks
// of particles, each block emitting its pairs in order, so the result is deterministic and sorted
// lexicographically regardless of the thread count. The exclusion callback is called serially.
//
// Cost: distance checks per particle ~ 27/2 * (number density) * cell^3, bounded for a bounded packing
// fraction; strongly polydisperse systems (r_max >> typical r) pay for the large cells.
#pragma once

#include "core/particle_state.h"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace stalk {

using ParticlePair = std::pair<std::uint32_t, std::uint32_t>;

class NeighbourList {
public:
    /// skin_m [m] > 0: extra distance beyond contact within which pairs are listed.
    explicit NeighbourList(double skin_m);

    /// Rebuild from the current positions and radii. `excluded(i, j)` (called with i < j; may be empty)
    /// removes pairs. Throws std::invalid_argument on non-finite positions or bad radii.
    void build(const ParticleState& state, const std::function<bool(std::uint32_t, std::uint32_t)>& excluded = {});

    /// True before the first build, when the particle count changed, or when some particle moved more
    /// than skin/2 since the last build. (Radius changes are not detected: rebuild explicitly.)
    bool needs_rebuild(const ParticleState& state) const;
    /// needs_rebuild() in pieces, for a parallel check: it is true exactly when stale() is true or
    /// moved(state, p0, p1) is true for some range of a partition of [0, size).
    bool stale(const ParticleState& state) const { return builds_ == 0 || state.size() != x_at_build_.size(); }
    /// Whether some particle in [p0, p1) moved more than skin/2 since the last build (requires !stale()).
    bool moved(const ParticleState& state, std::size_t p0, std::size_t p1) const {
        const double limit2 = 0.25 * skin_ * skin_;
        for (std::size_t i = p0; i < p1; ++i)
            if ((state.x[i] - x_at_build_[i]).squaredNorm() > limit2) return true;
        return false;
    }

    /// Listed pairs, i < j, sorted lexicographically (deterministic order).
    const std::vector<ParticlePair>& pairs() const { return pairs_; }

    std::size_t builds() const { return builds_; }                   ///< number of build() calls
    std::size_t distance_checks() const { return distance_checks_; }  ///< distance tests in the last build
    double skin() const { return skin_; }                             ///< [m]
    double cell_size() const { return cell_size_; }                   ///< [m] cell edge of the last build

private:
    double skin_;
    double cell_size_ = 0.0;
    std::size_t builds_ = 0;
    std::size_t distance_checks_ = 0;
    std::vector<ParticlePair> pairs_;
    std::vector<Vec3> x_at_build_;
    // scratch reused between builds (keeps their capacity)
    std::vector<std::uint32_t> cell_of_;
    std::vector<std::uint32_t> cell_start_;
    std::vector<std::uint32_t> cell_members_;
    std::vector<std::vector<ParticlePair>> block_pairs_;
};

/// Map per-pair history (e.g. tangential springs) from an old sorted pair list onto a new one: pairs
/// present in both keep their old value, new pairs get `fresh`. Both lists must be strictly increasing
/// (as NeighbourList::pairs() is); linear time (merge). new_data may be the same object as old_data.
template <class T>
void carry_over(const std::vector<ParticlePair>& old_pairs, const std::vector<T>& old_data,
                const std::vector<ParticlePair>& new_pairs, std::vector<T>& new_data, const T& fresh) {
    if (old_data.size() != old_pairs.size())
        throw std::invalid_argument("old_data.size() must be == old_pairs.size() (got " +
                                    std::to_string(old_data.size()) + " vs " + std::to_string(old_pairs.size()) +
                                    ")");
    auto not_increasing = [](const ParticlePair& a, const ParticlePair& b) { return !(a < b); };
    if (std::adjacent_find(old_pairs.begin(), old_pairs.end(), not_increasing) != old_pairs.end())
        throw std::invalid_argument("old_pairs must be strictly increasing (got an unsorted list)");
    if (std::adjacent_find(new_pairs.begin(), new_pairs.end(), not_increasing) != new_pairs.end())
        throw std::invalid_argument("new_pairs must be strictly increasing (got an unsorted list)");
    if (&old_data == &new_data) {
        const std::vector<T> copy(old_data);
        carry_over(old_pairs, copy, new_pairs, new_data, fresh);
        return;
    }
    const T fresh_copy = fresh;  // `fresh` may refer into new_data
    new_data.clear();
    new_data.reserve(new_pairs.size());
    std::size_t k = 0;
    for (const ParticlePair& p : new_pairs) {
        while (k < old_pairs.size() && old_pairs[k] < p) ++k;
        if (k < old_pairs.size() && old_pairs[k] == p)
            new_data.push_back(old_data[k]);
        else
            new_data.push_back(fresh_copy);
    }
}

}  // namespace stalk
