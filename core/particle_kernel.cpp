// Vectorised leapfrog update of free particles, with or without damping (see particle_kernel.h). Compiled like the bond
// kernel (-ffp-contract=fast -fno-math-errno, see core/CMakeLists.txt).
#include "core/particle_kernel.h"

#include "core/bond_kernel.h"

#include <bit>
#include <cmath>
#include <cstdint>

namespace stalk {

namespace {

template <std::size_t Lanes, bool Damped>
inline __attribute__((always_inline)) ParticleStepSums run(const ParticleStepArgs& a) {
    const std::size_t n = a.n;
    const double* __restrict M = a.mass;
    const double* __restrict In = a.inertia;
    const double* __restrict F = a.f;
    const double* __restrict T = a.t;
    double* __restrict X = a.x;
    double* __restrict V = a.v;
    double* __restrict W = a.w;
    double* __restrict Q = a.q;
    const double dt = a.dt, gx = a.gravity[0], gy = a.gravity[1], gz = a.gravity[2];
    const double alpha = a.local_damping, eta = a.viscous_damping;
    const double quarter_dt2 = 0.25 * dt * dt;
    double kin = 0, h2_max = 0, damp = 0, visc = 0;
    // sign(u) as in the general loop: +1, -1, or 0 for u == 0 (a blend, no branch)
    auto sgn = [](double u) { return (u > 0 ? 1.0 : 0.0) - (u < 0 ? 1.0 : 0.0); };
    // 1. velocities and positions
#pragma omp simd simdlen(Lanes) reduction(+ : kin, damp, visc) reduction(max : h2_max)
    for (std::size_t p = 0; p < n; ++p) {
        const double m = M[p], I = In[p];
        const double dt_m = dt / m, dt_I = dt / I;
        const double fx = F[3 * p] + m * gx, fy = F[3 * p + 1] + m * gy, fz = F[3 * p + 2] + m * gz;
        const double tx = T[3 * p], ty = T[3 * p + 1], tz = T[3 * p + 2];
        const double ux = V[3 * p], uy = V[3 * p + 1], uz = V[3 * p + 2];  // velocities before the step
        const double ox = W[3 * p], oy = W[3 * p + 1], oz = W[3 * p + 2];
        double vx, vy, vz, wx, wy, wz;
        if constexpr (Damped) {
            // local (Cundall) damping -alpha |F| sign(v) and viscous damping -eta m v, per component,
            // from the velocities before the step; their power at the mid-step velocity is dissipated
            const double dfx = -alpha * std::abs(fx) * sgn(ux), dfy = -alpha * std::abs(fy) * sgn(uy),
                         dfz = -alpha * std::abs(fz) * sgn(uz);
            const double dtx = -alpha * std::abs(tx) * sgn(ox), dty = -alpha * std::abs(ty) * sgn(oy),
                         dtz = -alpha * std::abs(tz) * sgn(oz);
            const double vfx = -eta * m * ux, vfy = -eta * m * uy, vfz = -eta * m * uz;
            const double vtx = -eta * I * ox, vty = -eta * I * oy, vtz = -eta * I * oz;
            vx = ux + (fx + dfx + vfx) * dt_m;
            vy = uy + (fy + dfy + vfy) * dt_m;
            vz = uz + (fz + dfz + vfz) * dt_m;
            wx = ox + (tx + dtx + vtx) * dt_I;
            wy = oy + (ty + dty + vty) * dt_I;
            wz = oz + (tz + dtz + vtz) * dt_I;
            const double mx = 0.5 * (ux + vx), my = 0.5 * (uy + vy), mz = 0.5 * (uz + vz);
            const double nx = 0.5 * (ox + wx), ny = 0.5 * (oy + wy), nz = 0.5 * (oz + wz);
            damp += -((dfx * mx + dfy * my + dfz * mz) + (dtx * nx + dty * ny + dtz * nz));
            visc += -((vfx * mx + vfy * my + vfz * mz) + (vtx * nx + vty * ny + vtz * nz));
        } else {
            vx = ux + fx * dt_m;
            vy = uy + fy * dt_m;
            vz = uz + fz * dt_m;
            wx = ox + tx * dt_I;
            wy = oy + ty * dt_I;
            wz = oz + tz * dt_I;
        }
        V[3 * p] = vx;
        V[3 * p + 1] = vy;
        V[3 * p + 2] = vz;
        W[3 * p] = wx;
        W[3 * p + 1] = wy;
        W[3 * p + 2] = wz;
        X[3 * p] += vx * dt;
        X[3 * p + 1] += vy * dt;
        X[3 * p + 2] += vz * dt;
        const double w2 = wx * wx + wy * wy + wz * wz;
        kin += 0.5 * m * (vx * vx + vy * vy + vz * vz) + 0.5 * I * w2;
        const double h2 = quarter_dt2 * w2;
        h2_max = h2_max < h2 ? h2 : h2_max;
    }
    // 2. orientations: q <- normalise(exp(w dt/2) q), cos/sin series while |w| dt/2 < 0.01
    const double half_dt = 0.5 * dt;
    auto rotate = [&](std::size_t p, double c, double s_over) {
        const double sx = s_over * W[3 * p], sy = s_over * W[3 * p + 1], sz = s_over * W[3 * p + 2];
        const double qx = Q[4 * p], qy = Q[4 * p + 1], qz = Q[4 * p + 2], qw = Q[4 * p + 3];
        const double nw = c * qw - sx * qx - sy * qy - sz * qz;
        const double nx = c * qx + sx * qw + sy * qz - sz * qy;
        const double ny = c * qy - sx * qz + sy * qw + sz * qx;
        const double nz = c * qz + sx * qy - sy * qx + sz * qw;
        const double inv = 1.0 / std::sqrt(nw * nw + nx * nx + ny * ny + nz * nz);
        Q[4 * p] = nx * inv;
        Q[4 * p + 1] = ny * inv;
        Q[4 * p + 2] = nz * inv;
        Q[4 * p + 3] = nw * inv;
    };
    if (h2_max < 1e-4) {
#pragma omp simd simdlen(Lanes)
        for (std::size_t p = 0; p < n; ++p) {
            const double h2 =
                quarter_dt2 * (W[3 * p] * W[3 * p] + W[3 * p + 1] * W[3 * p + 1] + W[3 * p + 2] * W[3 * p + 2]);
            const double c = 1.0 - h2 * (0.5 - h2 * (1.0 / 24.0));
            const double s_over = half_dt * (1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0)));
            rotate(p, c, s_over);
        }
    } else {
        for (std::size_t p = 0; p < n; ++p) {
            const double h2 =
                quarter_dt2 * (W[3 * p] * W[3 * p] + W[3 * p + 1] * W[3 * p + 1] + W[3 * p + 2] * W[3 * p + 2]);
            if (h2 < 1e-4) {
                rotate(p, 1.0 - h2 * (0.5 - h2 * (1.0 / 24.0)),
                       half_dt * (1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0))));
            } else {
                const double h = std::sqrt(h2);
                rotate(p, std::cos(h), half_dt * std::sin(h) / h);
            }
        }
    }
    return {kin, damp, visc};
}

inline __attribute__((always_inline)) bool nonzero(const double* __restrict a, std::size_t n) {
    std::uint64_t bits = 0;
    for (std::size_t k = 0; k < n; ++k) bits |= std::bit_cast<std::uint64_t>(a[k]) << 1;  // drop the sign bit
    return bits != 0;
}

inline __attribute__((always_inline)) bool nonzero_bytes(const std::uint8_t* __restrict a, std::size_t n) {
    unsigned bits = 0;
    for (std::size_t k = 0; k < n; ++k) bits |= a[k];
    return bits != 0;
}

template <bool D>
ParticleStepSums run_portable(const ParticleStepArgs& a) {
    return run<2, D>(a);
}
bool nonzero_portable(const double* a, std::size_t n) { return nonzero(a, n); }

#if defined(__x86_64__) && defined(__GNUC__)
#define STALK_HAVE_X86_VARIANTS 1
template <bool D>
__attribute__((target("avx2,fma"))) ParticleStepSums run_avx2(const ParticleStepArgs& a) {
    return run<4, D>(a);
}
__attribute__((target("avx2,fma"))) bool nonzero_avx2(const double* a, std::size_t n) { return nonzero(a, n); }
template <bool D>
__attribute__((target("avx512f,avx512vl,avx512dq,fma,prefer-vector-width=512"))) ParticleStepSums run_avx512(
    const ParticleStepArgs& a) {
    return run<8, D>(a);
}
#endif

}  // namespace

bool any_nonzero(const std::uint8_t* a, std::size_t n) { return nonzero_bytes(a, n); }

bool any_nonzero(const double* a, std::size_t n) {
#ifdef STALK_HAVE_X86_VARIANTS
    if (bond_kernel_isa() != BondKernelIsa::Portable) return nonzero_avx2(a, n);
#endif
    return nonzero_portable(a, n);
}

ParticleStepSums leapfrog_free_particles(const ParticleStepArgs& a) {
    const bool damped = a.local_damping > 0 || a.viscous_damping > 0;  // as Simulation::integrate_chunk
    switch (bond_kernel_isa()) {
#ifdef STALK_HAVE_X86_VARIANTS
        case BondKernelIsa::Avx512:
            return damped ? run_avx512<true>(a) : run_avx512<false>(a);
        case BondKernelIsa::Avx2Fma:
            return damped ? run_avx2<true>(a) : run_avx2<false>(a);
#endif
        default:
            return damped ? run_portable<true>(a) : run_portable<false>(a);
    }
}

}  // namespace stalk
