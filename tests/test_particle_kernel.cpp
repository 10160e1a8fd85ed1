// The vectorised leapfrog kernel (particle_kernel.h, used by Simulation for chunks of free particles)
// against the integrator's law written out here per particle, scalar and in the order of the general
// path (Simulation::integrate_range): random forces, torques and velocities of both signs and zeros,
// with and without local and viscous damping, small and large rotation angles, every instruction-set
// variant the CPU supports; plus one closed-form case of the damping power and a damped free fall
// through the Simulation (the kernel's sums booked in the energy account).
#include "core/bond_kernel.h"
#include "core/particle_kernel.h"
#include "core/simulation.h"
#include "tests/isa_fixtures.h"

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

using namespace stalk;
using stalk::testing::IsaGuard;
using stalk::testing::supported_isas;

namespace {

struct Particles {
    std::vector<double> m, I, f, t, x, v, w, q;
};

Particles make(std::size_t n, std::uint64_t seed, double omega_scale, double torque_scale) {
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
            p.t.push_back(torque_scale * U(rng));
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

/// The law of Simulation::integrate_range for free particles, one particle at a time; `scale` gets
/// the sums of the magnitudes of the terms (the round-off scale of sums that cancel).
ParticleStepSums reference(Particles& p, double dt, const double g[3], double alpha, double eta, ParticleStepSums& scale) {
    ParticleStepSums s;
    scale = ParticleStepSums{};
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
            vn[k] = vo + (F + Fd[k] + Fv[k]) * (dt / m);
            wn[k] = wo + (T + Td[k] + Tv[k]) * (dt / I);
        }
        for (int k = 0; k < 3; ++k) {
            const double vm = 0.5 * (p.v[3 * i + k] + vn[k]), wm = 0.5 * (p.w[3 * i + k] + wn[k]);
            s.damped -= Fd[k] * vm + Td[k] * wm;
            s.viscous -= Fv[k] * vm + Tv[k] * wm;
            scale.damped += std::abs(Fd[k] * vm) + std::abs(Td[k] * wm);
            scale.viscous += std::abs(Fv[k] * vm) + std::abs(Tv[k] * wm);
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

/// Largest error of `got` against `ref`, each relative to the size of the step's operands:
/// |before| + |ref - before| (a step that nearly cancels the old value keeps its absolute accuracy).
double max_rel(const std::vector<double>& got, const std::vector<double>& ref, const std::vector<double>& before) {
    double e = 0;
    for (std::size_t i = 0; i < got.size(); ++i) {
        const double scale = std::abs(before[i]) + std::abs(ref[i] - before[i]);
        e = std::max(e, std::abs(got[i] - ref[i]) / std::max(scale, 1e-300));
    }
    return e;
}

}  // namespace

TEST_CASE("the vectorised leapfrog step agrees with the integrator's law, damped and undamped", "[particle][kernel]") {
    IsaGuard guard;
    const double g[3] = {0.0, 0.0, -9.81};
    const double dt = 1e-6;
    // Tolerance: the kernel contracts products into FMAs and the cos/sin series (used while
    // |w| dt/2 < 0.01) differs from std::cos/std::sin by h^6/720 < 2e-15 at h = 0.01; each value is a
    // few operations deep, so agreement to 1e-13 relative to the size of its step's operands is
    // round-off; a wrong sign or a missing damping term shows at 1e-2 or more (a sign flipped in one
    // component failed 64 of these checks).
    constexpr double kTol = 1e-13;
    // (omega, torque scale): 1 rad/s and torques that change w by < 1e-2 rad/s per step: every
    // particle stays in the series branch (the all-series vector loop); 5e4 rad/s and torques changing
    // w by up to ~1e4 rad/s: |w| dt/2 up to ~0.03, chunks mix the series and the exact branch.
    for (const auto& [omega, torque] : {std::pair{1.0, 1e-10}, {5e4, 1e-3}})
        for (const auto& [alpha, eta] : {std::pair{0.0, 0.0}, {0.7, 0.0}, {0.0, 50.0}, {0.3, 20.0}})
            for (BondKernelIsa isa : supported_isas()) {
                set_bond_kernel_isa(isa);
                INFO("isa " << to_string(isa) << ", alpha " << alpha << ", eta " << eta << ", omega " << omega);
                // 37 particles: vector bodies and a remainder for every lane count
                const Particles before = make(37, 11, omega, torque);
                Particles ref = before, got = before;
                ParticleStepSums scale;
                const ParticleStepSums rs = reference(ref, dt, g, alpha, eta, scale);
                const ParticleStepSums ks = kernel(got, dt, g, alpha, eta);
                CHECK(max_rel(got.v, ref.v, before.v) < kTol);
                CHECK(max_rel(got.w, ref.w, before.w) < kTol);
                CHECK(max_rel(got.x, ref.x, before.x) < kTol);
                CHECK(max_rel(got.q, ref.q, before.q) < kTol);
                CHECK(ks.kinetic == Approx(rs.kinetic).epsilon(kTol));
                CHECK(std::abs(ks.damped - rs.damped) <= kTol * scale.damped);
                CHECK(std::abs(ks.viscous - rs.viscous) <= kTol * scale.viscous);
                if (alpha == 0) CHECK(ks.damped == 0);
                if (eta == 0) CHECK(ks.viscous == 0);
                if (alpha > 0) CHECK(scale.damped > 0);  // the damping terms were exercised
                if (eta > 0) CHECK(scale.viscous > 0);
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

TEST_CASE("a damped free fall: the simulation books the kernel's damping power and the account closes", "[particle][kernel][energy]") {
    // One sphere released at rest under gravity, local damping alpha (no bonds, contacts or external
    // loads: the vectorised kernel integrates it). The force m g and the velocity point the same way
    // from the second step on, so each step adds (1 - alpha) g dt to the speed and removes
    // alpha m g |v_mid| dt: closed forms for v_N and the dissipated energy, which with the kinetic
    // energy must equal the potential energy released.
    const double g = 9.81, dt = 1e-4, alpha = 0.4;
    const int N = 2000;
    Simulation sim;
    sim.state.add_sphere(Vec3::Zero(), 1e-3, 1000);
    sim.options.contacts = false;
    sim.options.gravity = Vec3(0, 0, -g);
    sim.options.local_damping = alpha;
    sim.options.time_step = dt;
    sim.initialize();
    for (int i = 0; i < N; ++i) sim.step();
    const double m = sim.state.mass[0];
    // step 1 from v = 0: sign(0) = 0, no damping, v_1 = g dt; then v_k = g dt (1 + (k - 1)(1 - alpha))
    auto v = [&](int k) { return k == 0 ? 0.0 : g * dt * (1.0 + (k - 1) * (1.0 - alpha)); };
    double dissipated = 0;
    for (int k = 2; k <= N; ++k) dissipated += alpha * m * g * 0.5 * (v(k - 1) + v(k)) * dt;
    const EnergyAccount& e = sim.update_energy();
    // closed forms summed in another order than the engine: agreement to 1e-12 relative is round-off
    CHECK(-sim.state.v[0].z() == Approx(v(N)).epsilon(1e-12));
    CHECK(e.local_damping == Approx(dissipated).epsilon(1e-12));
    CHECK(e.viscous_damping == 0);
    CHECK(e.kinetic == Approx(0.5 * m * v(N) * v(N)).epsilon(1e-12));
    // the released potential m g sum(v_k) dt (positions move with the new velocities) equals kinetic +
    // dissipated + m g v_N dt / 2 (the energy terms use mid-step velocities: sum(v_k - v_mid) = v_N / 2)
    double fall = 0;
    for (int k = 1; k <= N; ++k) fall += v(k) * dt;
    CHECK(-e.gravity_potential == Approx(m * g * fall).epsilon(1e-12));
    CHECK(-e.gravity_potential == Approx(e.kinetic + e.local_damping + 0.5 * m * g * v(N) * dt).epsilon(1e-12));
}
