// The vectorised leapfrog kernel (particle_kernel.h, used by Simulation for chunks of free particles)
// against the integrator's law written out here per particle, scalar and in the order of the general
// path (Simulation::integrate_range): random forces, torques and velocities of both signs and zeros,
// with and without local and viscous damping, small and large rotation angles, every instruction-set
// variant the CPU supports; plus one closed-form case of the damping power.
#include "core/bond_kernel.h"
#include "core/particle_kernel.h"

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

using namespace stalk;

namespace {

struct Particles {
    std::vector<double> m, I, f, t, x, v, w, q;
};

Particles make(std::size_t n, std::uint64_t seed, double omega_scale) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    Particles p;
    for (std::size_t i = 0; i < n; ++i) {
        const double r = 1e-3 * (1.5 + U(rng));
        p.m.push_back(1000 * 4.18879 * r * r * r);
        p.I.push_back(0.4 * p.m.back() * r * r);
        for (int k = 0; k < 3; ++k) {
            // every fifth component exactly zero: sign(0) = 0 is a case of the damping law
            const bool zero = (i * 3 + k) % 5 == 0;
            p.f.push_back(zero ? 0.0 : 10 * U(rng));
            p.t.push_back(1e-3 * U(rng));
            p.x.push_back(1e-2 * U(rng));
            p.v.push_back(zero ? 0.0 : U(rng));
            p.w.push_back((i * 3 + k) % 7 == 0 ? 0.0 : omega_scale * U(rng));
        }
        double qn = 0, qq[4];
        for (double& c : qq) c = U(rng), qn += c * c;
        for (double c : qq) p.q.push_back(c / std::sqrt(qn));
    }
    return p;
}

/// The law of Simulation::integrate_range for free particles, one particle at a time.
ParticleStepSums reference(Particles& p, double dt, const double g[3], double alpha, double eta) {
    ParticleStepSums s;
    auto sgn = [](double u) { return u > 0 ? 1.0 : (u < 0 ? -1.0 : 0.0); };
    for (std::size_t i = 0; i < p.m.size(); ++i) {
        const double m = p.m[i], I = p.I[i];
        double vn[3], wn[3], Fd[3], Td[3], Fv[3], Tv[3];
        for (int k = 0; k < 3; ++k) {
            const double F = p.f[3 * i + k] + m * g[k], T = p.t[3 * i + k];
            const double vo = p.v[3 * i + k], wo = p.w[3 * i + k];
            Fd[k] = -alpha * std::abs(F) * sgn(vo);
            Td[k] = -alpha * std::abs(T) * sgn(wo);
            Fv[k] = -eta * m * vo;
            Tv[k] = -eta * I * wo;
            vn[k] = vo + (F + Fd[k] + Fv[k]) * dt / m;
            wn[k] = wo + (T + Td[k] + Tv[k]) * dt / I;
        }
        for (int k = 0; k < 3; ++k) {
            const double vm = 0.5 * (p.v[3 * i + k] + vn[k]), wm = 0.5 * (p.w[3 * i + k] + wn[k]);
            s.damped -= Fd[k] * vm + Td[k] * wm;
            s.viscous -= Fv[k] * vm + Tv[k] * wm;
            p.v[3 * i + k] = vn[k];
            p.w[3 * i + k] = wn[k];
            p.x[3 * i + k] += vn[k] * dt;
        }
        const double w2 = wn[0] * wn[0] + wn[1] * wn[1] + wn[2] * wn[2];
        s.kinetic += 0.5 * m * (vn[0] * vn[0] + vn[1] * vn[1] + vn[2] * vn[2]) + 0.5 * I * w2;
        // exact rotation exp(w dt / 2) q, normalised
        const double h = 0.5 * dt * std::sqrt(w2);
        const double c = std::cos(h), so = h > 0 ? std::sin(h) / h * 0.5 * dt : 0.5 * dt;
        const double sx = so * wn[0], sy = so * wn[1], sz = so * wn[2];
        double* q = &p.q[4 * i];
        const double qx = q[0], qy = q[1], qz = q[2], qw = q[3];
        double nw = c * qw - sx * qx - sy * qy - sz * qz, nx = c * qx + sx * qw + sy * qz - sz * qy,
               ny = c * qy - sx * qz + sy * qw + sz * qx, nz = c * qz + sx * qy - sy * qx + sz * qw;
        const double inv = 1.0 / std::sqrt(nw * nw + nx * nx + ny * ny + nz * nz);
        q[0] = nx * inv, q[1] = ny * inv, q[2] = nz * inv, q[3] = nw * inv;
    }
    return s;
}

ParticleStepSums kernel(Particles& p, double dt, const double g[3], double alpha, double eta) {
    ParticleStepArgs a;
    a.n = p.m.size();
    a.mass = p.m.data();
    a.inertia = p.I.data();
    a.f = p.f.data();
    a.t = p.t.data();
    a.x = p.x.data();
    a.v = p.v.data();
    a.w = p.w.data();
    a.q = p.q.data();
    a.dt = dt;
    for (int k = 0; k < 3; ++k) a.gravity[k] = g[k];
    a.local_damping = alpha;
    a.viscous_damping = eta;
    return leapfrog_free_particles(a);
}

double max_rel(const std::vector<double>& a, const std::vector<double>& b, double floor) {
    double e = 0;
    for (std::size_t i = 0; i < a.size(); ++i) e = std::max(e, std::abs(a[i] - b[i]) / std::max(std::abs(b[i]), floor));
    return e;
}

struct IsaGuard {
    BondKernelIsa saved = bond_kernel_isa();
    ~IsaGuard() { set_bond_kernel_isa(saved); }
};

}  // namespace

TEST_CASE("the vectorised leapfrog step agrees with the integrator's law, damped and undamped", "[particle][kernel]") {
    IsaGuard guard;
    const double g[3] = {0.0, 0.0, -9.81};
    const double dt = 1e-6;
    // Tolerance: the kernel contracts products into FMAs and the cos/sin series (used while
    // |w| dt/2 < 0.01) differs from std::cos/std::sin by h^6/720 < 2e-15 at h = 0.01; each value is a
    // few operations deep, so agreement to 1e-13 relative (to a floor of the variable's scale) is
    // round-off; a wrong sign or a missing damping term would show at 1e-2 or more.
    constexpr double kTol = 1e-13;
    // omega_scale 1 rad/s: every particle takes the series branch; 5e4 rad/s: |w| dt/2 up to 0.025,
    // so chunks mix the series and the exact branch.
    for (double omega : {1.0, 5e4})
        for (const auto& [alpha, eta] : {std::pair{0.0, 0.0}, {0.7, 0.0}, {0.0, 50.0}, {0.3, 20.0}})
            for (BondKernelIsa isa : {BondKernelIsa::Portable, BondKernelIsa::Avx2Fma, BondKernelIsa::Avx512}) {
                if (!bond_kernel_isa_supported(isa)) continue;
                set_bond_kernel_isa(isa);
                INFO("isa " << to_string(isa) << ", alpha " << alpha << ", eta " << eta << ", omega " << omega);
                // 37 particles: vector bodies and a remainder for every lane count
                Particles ref = make(37, 11, omega), got = ref;
                const ParticleStepSums rs = reference(ref, dt, g, alpha, eta);
                const ParticleStepSums ks = kernel(got, dt, g, alpha, eta);
                CHECK(max_rel(got.v, ref.v, 1e-3) < kTol);
                CHECK(max_rel(got.w, ref.w, 1e-3 * omega) < kTol);
                CHECK(max_rel(got.x, ref.x, 1e-2) < kTol);
                CHECK(max_rel(got.q, ref.q, 1.0) < kTol);
                CHECK(ks.kinetic == Approx(rs.kinetic).epsilon(kTol));
                CHECK(ks.damped == Approx(rs.damped).epsilon(kTol).margin(1e-300));
                CHECK(ks.viscous == Approx(rs.viscous).epsilon(kTol).margin(1e-300));
                if (alpha > 0) CHECK(ks.damped > 0);  // local damping only removes energy
                if (alpha == 0) CHECK(ks.damped == 0);
                if (eta == 0) CHECK(ks.viscous == 0);
            }
}

TEST_CASE("local damping takes alpha |F| from a particle pushed along its motion", "[particle][kernel]") {
    // One particle, force F along +x, moving at v0 along +x: the damping force is -alpha F, so
    // v1 = v0 + (1 - alpha) F dt / m and the power removed is alpha F (v0 + v1) / 2 (closed form).
    const double m = 2e-3, F = 0.5, v0 = 0.1, dt = 1e-5, alpha = 0.7;
    Particles p;
    p.m = {m};
    p.I = {1e-9};
    p.f = {F, 0, 0};
    p.t = {0, 0, 0};
    p.x = {0, 0, 0};
    p.v = {v0, 0, 0};
    p.w = {0, 0, 0};
    p.q = {0, 0, 0, 1};
    const double g[3] = {0, 0, 0};
    const ParticleStepSums s = kernel(p, dt, g, alpha, 0.0);
    const double v1 = v0 + (1 - alpha) * F * dt / m;
    CHECK(p.v[0] == Approx(v1).epsilon(1e-14));
    CHECK(p.x[0] == Approx(v1 * dt).epsilon(1e-14));
    CHECK(s.damped == Approx(alpha * F * 0.5 * (v0 + v1)).epsilon(1e-14));
    CHECK(s.kinetic == Approx(0.5 * m * v1 * v1).epsilon(1e-14));
}
