// The bonds of a simulation: per-bond reference state kept apart from particle state,
// evaluated in parallel and gathered per particle in a fixed order, so results are bitwise
// identical whatever the number of OpenMP threads.
//
// Evaluation uses a packed structure-of-arrays copy of the intact bonds (bond_kernel.h), built
// from the public per-bond arrays when bonds are added or break (or `intact` is changed from
// outside). The reference state (pi, pj, section, limits, ref_i, ref_j) is fixed at creation:
// change it only through add(), or call invalidate() afterwards.
#pragma once

#include "core/aligned_vector.h"
#include "core/bond_kernel.h"
#include "core/particle_state.h"
#include "core/team_barrier.h"
#include "core/timoshenko_bond.h"

#include <cstdint>
#include <functional>
#include <new>
#include <unordered_map>
#include <utility>
#include <vector>

namespace stalk {

/// Index of a bond in a BondSet.
struct BondId {
    std::uint32_t value = 0;
};

/// One bond failure, recorded when it happens.
struct BreakEvent {
    double time = 0;               ///< [s]
    std::uint32_t bond = 0;        ///< bond index
    std::uint32_t i = 0, j = 0;    ///< particle indices
    Vec3 position = Vec3::Zero();  ///< bond mid-point at failure [m]
    BreakMode mode = BreakMode::None;
    double stress_ratio = 0;  ///< stress/strength of the failing criterion (>= 1)
};

struct BondSet {
    // topology and reference state
    std::vector<std::uint32_t> pi, pj;
    std::vector<BondSection> section;
    std::vector<BondLimits> limits;
    std::vector<Quat> ref_i, ref_j;
    std::vector<std::uint8_t> intact;
    TensionCriterion criterion = TensionCriterion::OuterFibre;
    std::vector<BreakEvent> breaks;  ///< every failure so far, in time order (bond order within a step)

    std::size_t size() const { return pi.size(); }
    std::size_t intact_count() const;

    /// Bond particles i and j at their current positions and orientations (length = current distance).
    BondId add(const ParticleState& s, std::uint32_t i, std::uint32_t j, const BondMaterial& mat,
               const BondLimits& lim);

    /// Mark bonds whose strengths are <= 0 as broken at time t (BreakMode::Initial). Returns their count.
    std::size_t break_nonpositive(double t);

    /// Evaluate all intact bonds, add their forces and moments to s.f / s.t, record failures at time t.
    /// Returns the number of bonds that broke in this call. Bonds that break brittly (softening 0) still
    /// act in this step; softening bonds (BondMaterial::softening > 0) are scaled by their damage law
    /// (soften_bond_loads) before the gather, serially in bond order, and break with zero load.
    std::size_t apply(ParticleState& s, double t);

    /// apply() in three parts, for a caller that runs a whole step as one parallel region
    /// (Simulation::step): begin_apply() serially, before the region (packs; team_size: the most
    /// threads the region may have); team_apply() by every thread of the team (the kernel blocks of
    /// its part, a barrier, the softening pass by thread 0 and a barrier when any bond softens, then
    /// the gather of the particles [p_begin, p_end): no barrier at the end; before_barrier (may be empty) runs
    /// after the thread's kernel blocks, before the barrier (also when no bond is intact); the ranges of the team must
    /// partition the particles; returns whether the team met at a barrier, false when no bond is
    /// intact); end_apply() once, by one thread, after that thread's team_apply (it touches no particle
    /// load, so it may overlap the other threads' gathers): strengths <= 0, failures recorded in bond
    /// order. Returns what apply() returns.
    void begin_apply(const ParticleState& s, int team_size);
    bool team_apply(ParticleState& s, const TeamPart& part, TeamBarrier& barrier, std::size_t p_begin,
                    std::size_t p_end, const std::function<void()>& before_barrier = {});
    /// After the barrier of team_apply (every thread gets the same answer): whether end_apply() will have
    /// anything to do beyond adding up, i.e. bonds broke in the kernel, strengths <= 0 are to be fixed
    /// up, or the softening pass ran. When false, end_apply() reads no particle state and changes
    /// nothing the particle loops read, so the other threads need not wait for it.
    bool failures_pending() const;
    std::size_t end_apply(const ParticleState& s, double t);

    /// Sum of strain energies and damping powers of intact bonds (from the last apply) [J], [W].
    double strain_energy() const;
    double damping_power() const;

    /// Loads of bond b from the last apply (for diagnostics; all zero before its first evaluation
    /// and for bonds broken by break_nonpositive; a bond broken in apply keeps its loads at failure).
    BondLoads loads_of(std::size_t b) const;
    /// Stress ratio of bond b from the last apply (same conventions as loads_of).
    double stress_ratio(std::size_t b) const;

    /// Rebuild the packed evaluation arrays at the next apply (after changing the reference state
    /// of existing bonds from outside).
    void invalidate() { packed_dirty_ = true; }
    /// Strain energy lost with bonds broken in the last apply, plus the energy dissipated by softening
    /// damage in it (U0 times the drop of (1 - d), U0 the undamaged strain energy) [J].
    double last_broken_energy() const { return last_broken_energy_; }
    /// Whether any bond softens (BondMaterial::softening > 0): the damage pass runs every apply.
    bool softening_active() const { return softening_; }
    /// Damage d in [0, 1] of bond b (0 for brittle bonds and before the peak).
    double damage(std::size_t b) const;
    /// Damage history of bond b (kappa: history maximum of the undamaged stress ratio).
    const BondDamage& damage_history(std::size_t b) const { return damage_[b]; }

    /// Sorted list of bonded pairs (i<j) among intact bonds, for contact exclusion.
    bool bonded(std::uint32_t i, std::uint32_t j) const;

    /// Per-particle fraction of its bonds that are broken (0 for particles without bonds).
    std::vector<double> particle_damage(std::size_t n_particles) const;

   private:
    void pack(std::size_t n_particles);
    /// Damage law on the kernel outputs of the softening bonds (serial, bond order); returns the bonds
    /// that break in this apply (brittle ones included), replacing the kernel's count.
    std::size_t soften();
    BondLoads slot_loads(std::size_t slot) const;
    // packed evaluation arrays: intact bonds in bond order, padded to whole kernel blocks
    bool packed_dirty_ = true;
    std::size_t n_active_ = 0, n_slots_ = 0, packed_particles_ = 0, packed_bonds_ = 0;
    std::vector<std::uint8_t> packed_intact_;  // `intact` at packing time
    std::vector<std::uint32_t> slot_bond_;     // slot -> bond
    std::vector<std::int32_t> bond_slot_;      // bond -> slot, -1 if not packed
    AlignedVector<std::uint64_t> slot_i_, slot_j_;
    AlignedVector<double> in_;                           // kernel inputs (bond_kernel.h layout)
    AlignedVector<double> out_;                          // kernel outputs (bond_kernel.h layout)
    AlignedVector<double> rec_;                          // kernel loads on the particles, kBondRecord per slot
    std::vector<std::uint32_t> special_slots_;  // slots with a strength <= 0 (fixed up after the kernel)
    bool damping_ = false;                      // any bond with damping
    bool softening_ = false;                    // any bond with softening > 0
    std::vector<BondDamage> damage_;            // per bond: softening history
    // CSR over particles: adj_slot_[adj_offset_[p] .. adj_offset_[p+1]) are the offsets in rec_ of the
    // record halves p receives, first of the bonds where p is i, then where p is j, each in bond order.
    std::vector<std::uint32_t> adj_offset_, adj_slot_;
    // Fused evaluation and gather (no softening): the particles with bonds ordered by the last kernel
    // block their records come from (ties by index); ready_[b] counts those whose last block is < b, so a
    // thread that has evaluated blocks up to b can gather them while their records are still in cache.
    std::vector<std::uint32_t> gather_order_, ready_, first_block_, last_block_;
    std::vector<std::uint32_t> block_cut_;  // per particle q (and n): where a thread starting at q starts its blocks
    std::unordered_map<std::uint32_t, BondLoads> failed_loads_;  // loads at failure of bonds broken in apply
    mutable std::vector<std::pair<std::uint32_t, std::uint32_t>> sorted_pairs_;  // cache for bonded()
    mutable bool pairs_dirty_ = true;
    double last_broken_energy_ = 0;
    // between begin_apply and end_apply
    struct alignas(64) TeamCount {
        std::size_t broken = 0;
    };
    BondKernelArgs args_{};
    std::vector<TeamCount> team_broken_;  // kernel failures per thread
    std::size_t softened_broken_ = 0;     // softening pass result (thread 0)
};

}  // namespace stalk
