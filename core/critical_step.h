// The critical time step of the leapfrog integrator with viscous bond dashpots, from the linearised
// bond network itself instead of a per-particle bound.
//
// Leapfrog with the dashpot forces taken at the lagged velocity v(n - 1/2) is, for a linear system with
// symmetric stiffness K >= 0 and damping C >= 0, stable when
//     u^T (dt^2 K + 2 dt C) u <= 4 u^T M u   for every u,
// i.e. when the largest eigenvalue of A(dt) = M^-1/2 (dt^2 K + 2 dt C) M^-1/2 is at most 4 (one mode:
// lam dt^2 + 2 d dt <= 4, the bound Simulation::estimate_time_step applies per particle). The per-particle
// (Gershgorin) form bounds the stiffness and the damping of a particle separately and adds them as if the
// stiffest and the most damped motion were the same; with the bonds' rotational and shear dashpots that
// overestimates the damping several times (measured: the default cutting specimen at damping ratio 0.7
// took a step 8.8x smaller than undamped, where one mode at zeta 0.7 would lose 1.9x).
//
// damped_bond_critical_step finds the largest dt with lambda_max(A(dt)) = 4 by Lanczos on A, matrix-free:
// K u and C u come from the bond law itself (timoshenko_bond_loads; K by a central difference of the
// elastic loads, C from the loads at velocities u, which are linear in them), at the state given. Only
// degrees of freedom that are integrated count (fixed axes and rotations are left out). Deterministic (a
// fixed start vector, serial sums).
#pragma once

#include "core/bond_set.h"
#include "core/particle_state.h"

#include <vector>

namespace stalk {

struct DampedStepEstimate {
    double dt = 0;          ///< [s] the critical step the iteration settled on (INFINITY without intact bonds)
    double a = 0, c = 0;    ///< Rayleigh quotients of M^-1/2 K M^-1/2 [1/s^2] and M^-1/2 C M^-1/2 [1/s] at the end
    int iterations = 0;     ///< operator applications (Lanczos vectors over all rounds)
    bool converged = false; ///< dt changed by less than the tolerance between the last two rounds
};

/// The largest dt with lambda_max(M^-1/2 (dt^2 K + 2 dt C) M^-1/2) = 4 for the intact bonds of `bonds` at
/// state `s` (see the file comment), by Lanczos (full re-orthogonalisation, `krylov_size` vectors) on
/// A(dt) with Rayleigh-Ritz: the projections of K and C on the basis give dt by bisection, and the next round
/// restarts from the Ritz vector at that dt, until dt changes by less than `tolerance` (at most 4 rounds).
/// A subspace's largest eigenvalue is at most the whole space's, so the dt returned lies at or slightly above
/// the true limit: a caller takes a margin (and a fraction of it). Measured on the default 828-sphere specimen
/// at zeta 0.7 against the dense fixed point (0.840775 us): 20 vectors, 4 rounds, +0.023 % (0.1 s); 40 vectors
/// +0.0017 %. (Power iteration, tried first, crept up on the spectrum's dense top cluster: +0.57 % after 90
/// iterations there, +1.85 % on a 72-sphere specimen at zeta 0.1.)
///
/// `viscous` (eta [1/s], SimulationOptions::viscous_damping) adds 2 dt eta to every eigenvalue. `local`
/// (alpha, SimulationOptions::local_damping): Cundall damping -alpha |F| sign(v_old) is not a dashpot; on the
/// highest mode, whose velocity before the step has the sign of its displacement, it points along F and makes
/// the bond loads (1 + alpha) F, so the condition becomes lambda_max((1 + alpha)(dt^2 K + 2 dt C) + 2 dt eta M) <= 4
/// (measured with the engine on the default specimen at bond damping 0.3 and alpha 0.7: stable at 1.0 us,
/// blown up at 1.1 us, where the network without alpha allows 1.67 us).
DampedStepEstimate damped_bond_critical_step(const ParticleState& s, const BondSet& bonds, double viscous = 0,
                                             double local = 0, int krylov_size = 20, double tolerance = 1e-4);

/// y = M^-1/2 K M^-1/2 u and z = M^-1/2 C M^-1/2 u for u in mass-scaled coordinates (6 per particle:
/// translation, then rotation; fixed degrees of freedom are zero in and out): the operator the iteration
/// uses, exposed so that a test can assemble it densely.
void damped_bond_operator(const ParticleState& s, const BondSet& bonds, const std::vector<double>& u,
                          std::vector<double>& y, std::vector<double>& z);

}  // namespace stalk
