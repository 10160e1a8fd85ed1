// One DEM simulation: particles, bonds, contacts and tools advanced by a symplectic leapfrog
// (velocity at half steps; rotation by the exact exponential map, no gyroscopic term for spheres).
// The Simulation composes the pieces and advances time; it does no file I/O (recorders do) and
// parses nothing (the laboratory and the apps do).
#pragma once

#include "core/bond_set.h"
#include "core/contact_set.h"
#include "core/energy_account.h"
#include "core/tool.h"

#include <exception>
#include <functional>
#include <stdexcept>
#include <string>
#include <array>
#include <vector>

namespace stalk {

struct SimulationOptions {
    double time_step = 0;            ///< [s]; 0 = automatic: time_step_fraction * critical step. An explicit value above the critical step is refused.
    double time_step_fraction = 0.3; ///< [-] fraction of the critical step used when time_step = 0; in (0, 1]
    Vec3 gravity = Vec3::Zero();     ///< [m/s²] (the laboratory sets (0,0,-9.81) where the test needs it)
    double local_damping = 0;        ///< Cundall local damping alpha [-] in [0, 1): F_d = -alpha |F| sign(v) per component
    double viscous_damping = 0;      ///< mass-proportional viscous damping eta [1/s] >= 0: F_d = -eta m v
    bool contacts = true;            ///< particle-particle contacts on/off
    ContactMaterial particle_material;  ///< contact material of the particles
    double neighbour_skin = 0;       ///< Verlet skin [m]; 0 = automatic: 0.2 * smallest radius
    double runaway_factor = 100;     ///< blow-up when kinetic + strain energy exceeds this factor times (initial energy + work in)
    double energy_floor = 1e-9;      ///< [J] absolute floor of that energy scale
    int check_interval = 100;        ///< [steps] how often the blow-up check runs (NaN is checked every step)
    bool balance_threads = true;     ///< resize the threads' parts of a step to their measured speeds (results do not change)
};
void validate(const SimulationOptions& o);

/// Thrown when a simulation blows up (NaN or energy runaway); the message says when and why.
struct SimulationBlowUp : std::runtime_error {
    using std::runtime_error::runtime_error;
};

/// Margin of the damped critical step below the Lanczos estimate (critical_step.h): the
/// subspace's largest eigenvalue is at most the whole space's, so its step lies at or
/// above the true limit (measured against the dense eigenvalues in test_critical_step).
constexpr double kDampedStepMargin = 0.02;

/// Stability estimate of the explicit scheme.
struct TimeStepEstimate {
    /// [s] from a Gershgorin bound on the bond stiffness (mass-scaled), per particle: the largest dt with
    /// (1 + alpha) lam dt^2 + 2 eta dt <= 4 (2/omega_max without the options' local damping alpha and
    /// viscous damping eta); with viscous bond damping the limit of the linearised network with the
    /// options' viscous and local damping (critical_step.h) less kDampedStepMargin, at most the bound
    /// without bond dashpots
    double bonds = INFINITY;
    double bonds_bound = INFINITY;  ///< [s] the per-particle bound alone (stiffness and all damping per particle)
    int damped_iterations = 0;      ///< operator applications of the damped limit (0: no damping)
    double contacts = INFINITY;  ///< [s] Rayleigh time step of the contact material (INFINITY without contacts)
    double critical() const { return bonds < contacts ? bonds : contacts; }
};

class Simulation {
   public:
    ParticleState state;
    BondSet bonds;
    std::vector<Tool> tools;
    SimulationOptions options;

    /// Validate everything, break bonds with strength <= 0, fix the time step. Call once before stepping.
    void initialize();
    TimeStepEstimate estimate_time_step() const;

    /// One time step. Forces and torques are accumulated in state.f / state.t, which are the step's
    /// scratch: step() leaves them zero for the next step (they are not the last step's loads).
    /// The same as run(1): with several threads a parallel region for the one step.
    void step();
    /// Up to max_steps steps; after each, after_step (may be empty) is called and the run stops when it
    /// returns false. Returns the steps taken. With several threads the steps run in one parallel
    /// region and after_step on thread 0 inside it (it must not start threads that wait for the
    /// team) and must not move particles (it may read anything: the neighbour-list check of the
    /// next step is made before it; between run() calls the state may be changed freely); results are
    /// bitwise those of step() in a loop. Exceptions propagate after the region.
    std::size_t run(std::size_t max_steps, const std::function<bool()>& after_step = {});
    /// Step until time >= t_end; `observer` (may be empty) is called every `every` steps and at the end.
    void run_until(double t_end, const std::function<void(const Simulation&)>& observer = {}, std::size_t every = 0);

    double time() const { return time_; }
    double dt() const { return dt_; }
    /// Set the time step after initialize() without the stability check (stability studies and their tests:
    /// a step above the critical one is taken as given, and the run may blow up). dt > 0 and finite.
    void set_time_step_unchecked(double dt);
    std::size_t steps() const { return steps_; }
    std::size_t initially_broken() const { return initially_broken_; }
    const EnergyAccount& energy() const { return energy_; }
    /// Refresh the stored-energy terms of the account (bond strain energy needs a sum over bonds).
    const EnergyAccount& update_energy();
    const ContactStats& contact_stats() const { return contact_stats_; }
    std::size_t neighbour_builds() const { return contacts_.neighbour_builds(); }
    /// Cuts of the threads' parts of the work after the last multi-threaded step (nt + 1 fractions
    /// from 0 to 1; empty before one): thread k takes [bounds[k], bounds[k+1]) of every list.
    const std::vector<double>& team_bounds() const { return team_bounds_; }
    /// Set those cuts (for a team of bounds.size() - 1 threads; 0 first, 1 last, non-decreasing;
    /// std::invalid_argument otherwise). Balancing goes on from them unless options.balance_threads is off.
    void set_team_bounds(const std::vector<double>& bounds);

   private:
    /// Partial sums per particle chunk: kinetic energy, powers of external loads, local damping,
    /// viscous damping, constraints; rolling-torque power before and after the update.
    // 7 sums per particle chunk, padded to 8 doubles (a cache line: the chunks of two threads share none)
    static constexpr std::size_t kSums = 8;
    /// The part of a step after the bonds, run by every thread of the team (part; a lone thread: TeamPart{}):
    /// contacts, then per particle chunk the gathered loads, the leapfrog update and the zeroing of
    /// f / t for the next step. Fixed chunks, partial sums per chunk: independent of nt.
    void step_team(const TeamPart& part);
    /// Particle-particle contacts on, or any tool: the contact phases run.
    bool any_contacts() const { return options.contacts || !tools.empty(); }
    /// One step on a lone thread (no parallel region).
    void step_serial();
    /// OpenMP threads a step started here would have (1 inside a parallel region).
    int planned_team() const;
    /// A step in three parts: step_begin (serial: scratch, contact and bond preparation for a team of
    /// at most `team`), step_phases (every thread of the team; a failure of the serial part is stored
    /// in `error` by thread 0), step_end (serial: contact sums, energy account, tools, time, blow-up
    /// check).
    void step_begin(int team);
    /// The team phases must not throw: an exception cannot leave an OpenMP region (std::terminate),
    /// and catching it in one thread would leave the others at a barrier. Only the serial parts run
    /// by thread 0 are caught (into `error`) and rethrown after the region.
    void step_phases(int tid, int nt, std::exception_ptr& error);
    void step_end();
    /// After a step's phases, serial: resize the threads' parts to their measured speeds.
    void balance_team(int nt);
    /// Leapfrog update of the particles of chunk c (kParticleChunk each), partial sums to sums[0..4].
    void integrate_chunk(std::size_t c, double* sums);
    /// Leapfrog update of particles [p0, p1); writes kinetic energy and the powers of the terms in use
    /// (external, local damping, viscous damping, constraints) to sums[0..4]. The optional terms are
    /// compile-time switches so the common case (none of them) runs a lean loop.
    template <bool Dof, bool Ext, bool Damp>
    void integrate_range(std::size_t p0, std::size_t p1, double* sums);
    void check_blow_up(bool full);
    ContactSet contacts_;
    double dt_ = 0;
    // Written by thread 0 and kept off the lines the other threads read during a step (each such write
    // would cost them a transfer from thread 0's core every step): the energy account and contact sums
    // (also written during the step, after the bonds' failures), then, on a line of their own, time and
    // step count (the other threads read the time in the tool contacts) and the balancer's filter state.
    alignas(64) ContactStats contact_stats_;
    EnergyAccount energy_;
    alignas(64) double time_ = 0;
    std::size_t steps_ = 0;
    bool forces_zero_ = false;  // state.f / state.t were left zero by the last step
    // balance_team's filtered cuts (thread 0 only), published to team_bounds_ when a cut moves by most of
    // a particle chunk; team_target_size_ values in use (0: not started)
    alignas(64) std::array<double, TeamBarrier::kTracked + 1> team_target_{};
    std::size_t team_target_size_ = 0;
    alignas(64) std::size_t initially_broken_ = 0;
    bool initialized_ = false;
    std::vector<Vec3> x0_;  // positions at initialisation (gravity potential reference)
    bool has_bond_damping_ = false;
    AlignedVector<double> integrate_sums_;  // kSums per particle chunk
    std::vector<std::uint8_t> chunk_external_;  // per particle chunk: any external load (scan_external_loads)
    /// Which chunks carry external loads (state.f_external / t_external), at the start of every run().
    void scan_external_loads();
    TeamBarrier barrier_;                 // of the step's parallel region
    struct alignas(64) TeamWork {
        std::uint64_t ticks = 0;
    };
    std::vector<double> team_bounds_;    // cuts of the threads' parts (TeamPart), nt + 1 fractions
    std::vector<TeamWork> team_work_;    // per thread: work ticks of the last step
};

}  // namespace stalk
