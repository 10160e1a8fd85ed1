// One DEM simulation: particles, bonds, contacts and tools advanced by a symplectic leapfrog
// (velocity at half steps; rotation by the exact exponential map, no gyroscopic term for spheres).
// The Simulation composes the pieces and advances time; it does no file I/O (recorders do) and
// parses nothing (the laboratory and the apps do).
#pragma once

#include "core/bond_set.h"
#include "core/contact_set.h"
#include "core/energy_account.h"
#include "core/tool.h"

#include <functional>
#include <stdexcept>
#include <string>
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
};
void validate(const SimulationOptions& o);

/// Thrown when a simulation blows up (NaN or energy runaway); the message says when and why.
struct SimulationBlowUp : std::runtime_error {
    using std::runtime_error::runtime_error;
};

/// Stability estimate of the explicit scheme.
struct TimeStepEstimate {
    double bonds = INFINITY;     ///< [s] 2/omega_max from a Gershgorin bound on the bond stiffness (mass-scaled)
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
    void step();
    /// Step until time >= t_end; `observer` (may be empty) is called every `every` steps and at the end.
    void run_until(double t_end, const std::function<void(const Simulation&)>& observer = {}, std::size_t every = 0);

    double time() const { return time_; }
    double dt() const { return dt_; }
    std::size_t steps() const { return steps_; }
    std::size_t initially_broken() const { return initially_broken_; }
    const EnergyAccount& energy() const { return energy_; }
    /// Refresh the stored-energy terms of the account (bond strain energy needs a sum over bonds).
    const EnergyAccount& update_energy();
    const ContactStats& contact_stats() const { return contact_stats_; }
    std::size_t neighbour_builds() const { return contacts_.neighbour_builds(); }

   private:
    /// Partial sums per particle chunk: kinetic energy, powers of external loads, local damping,
    /// viscous damping, constraints; rolling-torque power before and after the update.
    static constexpr std::size_t kSums = 7;
    /// The part of a step after the bonds, run by thread tid of a team of nt (nt = 1: a lone thread):
    /// contacts, then per particle chunk the gathered loads, the leapfrog update and the zeroing of
    /// f / t for the next step. Fixed chunks, partial sums per chunk: independent of nt.
    void step_team(int tid, int nt);
    /// Leapfrog update of the particles of chunk c (kParticleChunk each), partial sums to sums[0..4].
    void integrate_chunk(std::size_t c, double* sums);
    /// Leapfrog update of particles [p0, p1); writes kinetic energy and the powers of the terms in use
    /// (external, local damping, viscous damping, constraints) to sums[0..4]. The optional terms are
    /// compile-time switches so the common case (none of them) runs a lean loop.
    template <bool Dof, bool Ext, bool Damp>
    void integrate_range(std::size_t p0, std::size_t p1, double* sums);
    void check_blow_up(bool full);
    ContactSet contacts_;
    ContactStats contact_stats_;
    EnergyAccount energy_;
    double time_ = 0, dt_ = 0;
    std::size_t steps_ = 0;
    std::size_t initially_broken_ = 0;
    bool initialized_ = false;
    std::vector<Vec3> x0_;  // positions at initialisation (gravity potential reference)
    bool has_bond_damping_ = false;
    std::vector<double> integrate_sums_;  // kSums per particle chunk
    bool forces_zero_ = false;            // state.f / state.t were left zero by the last step
    TeamBarrier barrier_;                 // of the step's parallel region
};

}  // namespace stalk
