// Contacts of a simulation: Hertz–Mindlin between particles that are not bonded (bonded pairs
// carry only their bond; a pair starts touching through contact as soon as its bond breaks), and
// between particles and rigid tools. Per-contact results are stored and gathered per particle in a
// fixed order, so results are identical whatever the number of threads.
#pragma once

#include "core/aligned_vector.h"
#include "core/bond_set.h"
#include "core/hertz_mindlin.h"
#include "core/neighbour_list.h"
#include "core/tool.h"

#include <exception>
#include <memory>
#include <vector>

namespace stalk {

/// Energy and power of all contacts in the last evaluation.
struct ContactStats {
    double elastic_energy = 0;   ///< [J]
    double damping_power = 0;    ///< [W]
    double friction_power = 0;   ///< [W]
    std::size_t active = 0;      ///< particle-particle contacts with overlap > 0
    std::size_t tool_active = 0; ///< particle-tool contacts with overlap > 0
};

/// Particles per chunk of the per-step particle loops (Simulation::step): the unit of work and of the
/// partial sums, fixed whatever the number of threads.
constexpr std::size_t kParticleChunk = 32;
/// Listed pairs per chunk of the pair loop (same role).
constexpr std::size_t kPairChunk = 64;

/// The contact part of a step, in phases that the step's OpenMP region runs (Simulation::step):
///   prepare()          serial: sizes the scratch, decides whether the neighbour list is to be rebuilt
///                      (stale, or some particle moved beyond skin/2: the check chunk_moved() made after
///                      the previous step's integration, or a check here when that is not known to be of
///                      the current positions: the first step of a run());
///   team_evaluate()    every thread of the team, when no rebuild is due (pairs_early()): the listed pairs
///                      of its pair chunks evaluated into per-pair storage, no barrier (it may run beside
///                      the bonds: it reads positions and velocities only);
///   team_pairs()       every thread of the team, when pairs_due() (a rebuild is due, or bonds broke in
///                      this step, after a barrier): rebuild by thread 0, every listed pair evaluated
///                      (barriers inside; the tangential springs start again from the step's start);
///   chunk_loads()      per particle chunk, after a barrier that follows the pair evaluation: the pair
///                      loads gathered in a fixed order, then the tool contacts of the chunk's particles,
///                      added to s.f / s.t; partial sums per chunk; tool contacts are evaluated only for
///                      the chunk's particles that may touch the tool (within a margin at the chunk's last
///                      list build; the list is rebuilt before particle motion plus tool motion could use
///                      up the margin), which gives the same contacts as testing every particle;
///   chunk_moved()      per particle chunk, after its integration: the neighbour-list check for the next step;
///   finish()           serial: partial sums added in chunk order (tool force, torque, work; stats); the
///                      new tangential springs take over.
/// Every sum runs over fixed chunks in a fixed order, so results do not depend on the thread count.
class ContactSet {
   public:
    /// skin [m] of the Verlet list (> 0).
    void setup(const ParticleState& s, const ContactMaterial& particle_material, double skin);
    /// Bonds broke in the current step, after prepare(): the list is rebuilt in this step's
    /// team_pairs() (bonded pairs are excluded from it) and not again at the next prepare().
    void invalidate() {
        force_rebuild_ = true;
        stale_ = particles_;
    }

    /// Serial, before the team phases. particles: particle-particle contacts on.
    void prepare(const ParticleState& s, std::vector<Tool>& tools, bool particles);
    /// After prepare(): the listed pairs may be evaluated now (team_evaluate), no rebuild being due.
    bool pairs_early() const { return early_; }
    /// Every thread of a team, when pairs_early(): evaluates the pairs of its pair chunks (no barrier).
    void team_evaluate(const ParticleState& s, double dt, const TeamPart& part);
    /// Whether team_pairs() must run in this step: particle contacts on and either not evaluated early
    /// or invalidated since (read it after a barrier that follows the last invalidate()).
    bool pairs_due() const { return particles_ && (!early_ || stale_); }
    /// Called by every thread of a team (a lone thread: no barriers) when pairs_due(), after a barrier,
    /// before chunk_loads(); rebuilds the list (thread 0) if it is due, evaluates the listed pairs; ends
    /// with a barrier when any pair is listed. Returns false on every thread when the neighbour-list
    /// rebuild threw (finish() rethrows it).
    bool team_pairs(const ParticleState& s, const BondSet& bonds, double dt, const TeamPart& part,
                    TeamBarrier& barrier);
    /// The neighbour-list check of chunk c, after its particles were integrated (for the next prepare()).
    void chunk_moved(const ParticleState& s, std::size_t c);
    /// The positions may have changed since the last step: the next prepare() checks them itself.
    void forget_moved() { moved_valid_ = false; }
    /// Loads on particles [c kParticleChunk, ...) of chunk c: adds to s.f / s.t, sets the rolling torques.
    void chunk_loads(ParticleState& s, std::vector<Tool>& tools, std::size_t c, double t, double dt);
    /// Serial, after every chunk: sets tool.force / torque, adds tool work; returns the stats.
    ContactStats finish(std::vector<Tool>& tools, double dt);

    std::size_t neighbour_builds() const { return list_ ? list_->builds() : 0; }
    /// Rolling torques on the particles from the last step (zero without contacts).
    const AlignedVector<Vec3>& rolling_torques() const { return rolling_; }
    std::size_t pair_count() const { return list_ ? list_->pairs().size() : 0; }

   private:
    void rebuild(const ParticleState& s, const BondSet& bonds);
    ContactMaterial material_;
    std::unique_ptr<NeighbourList> list_;
    bool force_rebuild_ = true;
    // per step (set by prepare)
    bool particles_ = false;  // particle-particle contacts this step
    bool stale_ = false;      // the list must be rebuilt whatever the particles did
    std::size_t n_ = 0, n_chunks_ = 0;
    bool early_ = false;      // pairs evaluated beside the bonds (no rebuild due at prepare())
    struct alignas(64) Moved {  // a cache line each: the chunks of two threads share none
        std::uint8_t moved = 0;
    };
    std::vector<Moved> moved_;  // per particle chunk: some particle moved beyond skin/2
    bool moved_valid_ = false;         // moved_ was checked after the last step's integration
    std::exception_ptr rebuild_error_;
    std::vector<ContactPair> pair_params_;
    std::vector<Vec3> springs_, springs_next_;  // tangential springs at the step's start, after it
    struct PairResult {
        Vec3 f_i, t_i, t_j, roll_i;
        double energy, damping, friction;
        std::uint8_t active;
    };
    std::vector<PairResult> results_;
    struct alignas(64) Partial {  // sums of one chunk (one cache line at least: no false sharing)
        Vec3 force = Vec3::Zero(), torque = Vec3::Zero();  // on the tool
        double power = 0, energy = 0, damping = 0, friction = 0;
        std::size_t active = 0;
        bool operator==(const Partial& o) const {  // (a chunk without contacts sums to zero every step)
            return force == o.force && torque == o.torque && power == o.power && energy == o.energy &&
                   damping == o.damping && friction == o.friction && active == o.active;
        }
    };
    std::vector<Partial> pair_partials_;  // per pair chunk
    std::vector<Partial> tool_partials_;  // per (tool, particle chunk): tool * n_chunks_ + chunk
    AlignedVector<Vec3> rolling_;  // per particle, written by the chunk owner
    std::vector<std::uint32_t> adj_offset_, adj_entry_;  // CSR over pairs: 2*pair + side
    std::vector<std::vector<ContactPair>> tool_pairs_;
    // tool candidate lists per particle chunk (see chunk_loads)
    void build_tool_lists(const ParticleState& s, const std::vector<Tool>& tools, std::size_t c);
    struct ToolChunk {
        Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  // tool pose at the chunk's list build
        Vec3 origin = Vec3::Zero();
        std::vector<std::uint32_t> near;  // the chunk's particles that may touch the tool, ascending
    };
    double tool_margin_ = 0;                   // [m] distance margin of the candidate lists
    std::vector<ToolChunk> tool_chunks_;       // tool * n_chunks_ + chunk
    std::vector<std::uint8_t> chunk_listed_;   // per chunk: candidate lists valid
    AlignedVector<Vec3> x_tool_build_;         // particle positions at their chunk's list build
    std::vector<Vec3> chunk_centre_;           // per chunk, at its build: centroid and radius about it
    std::vector<double> chunk_radius_;
    std::vector<ToolGeometry> tool_geometry_;  // geometry the lists were built for
};

}  // namespace stalk
