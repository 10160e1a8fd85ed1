// Vectorised leapfrog update of free particles (no prescribed DOF, no external loads; local and
// viscous damping optional): the common case of Simulation::integrate(), which keeps the general path
// for chunks with prescribed DOF or external loads.
//
// Same instruction-set variants and dispatch as the bond kernel (bond_kernel.h). The caller passes
// fixed chunks of particles, so which instructions update a particle (vector body or remainder)
// depends only on its index, never on the number of threads.
#pragma once

#include <cstddef>
#include <cstdint>

namespace stalk {

struct ParticleStepArgs {
    std::size_t n = 0;  ///< particles in the range (pointers below point at its first particle)
    const double* mass = nullptr;
    const double* inertia = nullptr;
    const double* f = nullptr;  ///< force [3n]
    const double* t = nullptr;  ///< torque [3n]
    double* x = nullptr;        ///< position [3n]
    double* v = nullptr;        ///< velocity [3n]
    double* w = nullptr;        ///< angular velocity [3n]
    double* q = nullptr;        ///< orientation [4n], Eigen coefficient order x, y, z, w
    double dt = 0;
    double gravity[3] = {0, 0, 0};
    double local_damping = 0;    ///< Cundall alpha: force -alpha |F_k| sign(v_k) per component
    double viscous_damping = 0;  ///< eta [1/s]: force -eta m v, torque -eta I w
};

/// Energy sums of one range, each summed in a fixed order for a given n.
struct ParticleStepSums {
    double kinetic = 0;  ///< kinetic energy after the update [J]
    double damped = 0;   ///< power removed by local damping at the mid-step velocities [W] (negative in a step that reverses a velocity)
    double viscous = 0;  ///< power removed by viscous damping at the mid-step velocities [W]
};

/// v += (f + m g + f_d) dt/m, w += (t + t_d) dt/I, x += v dt, q <- normalise(exp(w dt/2) q), with the
/// damping forces f_d, t_d taken from the velocities before the step (the same law and energy terms as
/// the general path of Simulation::integrate_range); returns the range's energy sums.
ParticleStepSums leapfrog_free_particles(const ParticleStepArgs& a);

/// Whether any of a[0..n) is non-zero (-0 counts as zero, NaN as non-zero).
bool any_nonzero(const double* a, std::size_t n);
/// Whether any of a[0..n) is non-zero.
bool any_nonzero(const std::uint8_t* a, std::size_t n);

}  // namespace stalk
