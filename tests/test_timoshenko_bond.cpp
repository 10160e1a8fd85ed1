// Verification of the Timoshenko beam bond against closed-form beam mechanics (physics.md §6).
#include "tests/beam_fixtures.h"

#include <catch2/catch.hpp>

using namespace stalk;
using namespace stalk::testing;

namespace {

// Static solutions are reached by dynamic relaxation; the relaxation residual (kinetic/strain
// < 1e-12) leaves a relative error far below 1e-4, and the load is small (tip rotation ~1e-4 rad)
// so geometric nonlinearity of the corotational formulation is O(1e-8). A chain of exact Timoshenko
// elements reproduces the closed form exactly, so the 1 % tolerance of the issue is generous; we
// assert 0.2 % to catch a wrong shear factor (which would change the 5-sphere result by > 1 %).
constexpr double kStaticTol = 2e-3;

double cantilever_tip(int n, Vec3 load, Vec3 torque, int component, bool rotation = false) {
    ChainSpec c;
    c.spheres = n;
    Simulation sim = make_chain(c);
    sim.state.dof[0] = kFixAll;
    sim.state.f_external[n - 1] = load;
    sim.state.t_external[n - 1] = torque;
    sim.options.local_damping = 0.7;
    sim.initialize();
    relax(sim);
    if (rotation) {
        const Eigen::AngleAxisd aa(sim.state.q[n - 1]);
        return (aa.angle() * aa.axis())[component];
    }
    return sim.state.x[n - 1][component] - 2.0 * c.radius * (n - 1) * (component == 0 ? 1 : 0);
}

}  // namespace

TEST_CASE("cantilever chains: tip deflection matches Timoshenko closed form", "[bond][static]") {
    for (int n : {5, 20}) {
        ChainSpec c;
        c.spheres = n;
        const Section s = section_of(c);
        const double L = s.L_elem * (n - 1);
        const double P = 1e-3 * s.E * s.I / (L * L);  // tip rotation ~ PL^2/(2EI) = 5e-4 rad
        const double expected = P * L * L * L / (3 * s.E * s.I) + P * L / (s.kappa * s.G * s.A);
        const double got = cantilever_tip(n, Vec3(0, P, 0), Vec3::Zero(), 1);
        INFO("n = " << n << " expected " << expected << " got " << got);
        CHECK(got == Approx(expected).epsilon(kStaticTol));
        // and the shear term matters: Euler-Bernoulli alone is off by more than the tolerance for n = 5
        if (n == 5) CHECK(std::abs(got - P * L * L * L / (3 * s.E * s.I)) > 5 * kStaticTol * expected);
    }
}

TEST_CASE("axial extension and torsion of a cantilever chain", "[bond][static]") {
    const int n = 10;
    ChainSpec c;
    c.spheres = n;
    const Section s = section_of(c);
    const double L = s.L_elem * (n - 1);
    const double P = 1e-5 * s.E * s.A;  // strain 1e-5
    const double ux = cantilever_tip(n, Vec3(P, 0, 0), Vec3::Zero(), 0);
    CHECK(ux == Approx(P * L / (s.E * s.A)).epsilon(5e-4));  // 0.05 % (the issue asks for 0.5 %): axial is linear in u exactly, the rest is the quasi-static settling
    const double T = 1e-4 * s.G * s.J / L;
    const double theta = cantilever_tip(n, Vec3::Zero(), Vec3(T, 0, 0), 0, true);
    CHECK(theta == Approx(T * L / (s.G * s.J)).epsilon(kStaticTol));
}

TEST_CASE("simply supported chain, central load", "[bond][static]") {
    const int n = 21;  // odd: a sphere at mid-span
    ChainSpec c;
    c.spheres = n;
    const Section s = section_of(c);
    const double L = s.L_elem * (n - 1);
    const double W = 1e-3 * s.E * s.I / (L * L);
    Simulation sim = make_chain(c);
    sim.state.dof[0] = kFixTrans;           // pin
    sim.state.dof[n - 1] = kFixY | kFixZ;   // roller
    sim.state.f_external[n / 2] = Vec3(0, -W, 0);
    sim.options.local_damping = 0.7;
    sim.initialize();
    relax(sim);
    const double expected = W * L * L * L / (48 * s.E * s.I) + W * L / (4 * s.kappa * s.G * s.A);
    CHECK(-sim.state.x[n / 2].y() == Approx(expected).epsilon(kStaticTol));
}

namespace {
/// Period from successive upward zero crossings of a signal sampled every dt (linear interpolation).
/// Hysteresis: a crossing counts only after the signal has been below -half its amplitude, so the
/// small high-mode jitter of a lumped chain cannot add or hide crossings.
double mean_period(const std::vector<double>& y, double dt) {
    double amp = 0;
    for (double v : y) amp = std::max(amp, std::abs(v));
    std::vector<double> crossings;
    bool armed = false;
    for (std::size_t k = 1; k < y.size(); ++k) {
        if (y[k] < -0.5 * amp) armed = true;
        if (armed && y[k - 1] < 0 && y[k] >= 0) {
            crossings.push_back((k - 1 + y[k - 1] / (y[k - 1] - y[k])) * dt);
            armed = false;
        }
    }
    REQUIRE(crossings.size() >= 3);
    return (crossings.back() - crossings.front()) / static_cast<double>(crossings.size() - 1);
}
}  // namespace

TEST_CASE("natural frequencies of chains", "[bond][dynamic]") {
    SECTION("first bending mode of a simply supported chain") {
        // Euler-Bernoulli reference f1 = pi/(2L^2) sqrt(EI/rho_l); with 40 elements of slenderness
        // L/r_b = 80 the shear and rotary-inertia corrections are ~0.3 % and ~0.1 %, discretisation
        // (lumped masses) ~0.1 %: the 3 % tolerance is asserted.
        const int n = 41;
        ChainSpec c;
        c.spheres = n;
        const Section s = section_of(c);
        Simulation sim = make_chain(c);
        const double L = s.L_elem * (n - 1);
        sim.state.dof[0] = kFixTrans;
        sim.state.dof[n - 1] = kFixY | kFixZ;
        for (int k = 0; k < n; ++k) sim.state.v[k].y() = 1e-3 * std::sin(M_PI * k / (n - 1));
        sim.initialize();
        const double rho_l = sim.state.mass[1] / s.L_elem;
        const double f_ref = M_PI / (2 * L * L) * std::sqrt(s.E * s.I / rho_l);
        std::vector<double> y;
        const int steps = static_cast<int>(4.5 / f_ref / sim.dt());
        for (int k = 0; k < steps; ++k) {
            sim.step();
            y.push_back(sim.state.x[n / 2].y());
        }
        INFO("f " << 1.0 / mean_period(y, sim.dt()) << " Hz against " << f_ref);
        CHECK(1.0 / mean_period(y, sim.dt()) == Approx(f_ref).epsilon(0.01));
    }
    SECTION("first axial mode of a fixed-free chain") {
        // Reference f1 = 1/(4L) sqrt(EA/rho_l); the free-end sphere carries half an element's mass
        // (consistent lumping), 30 elements: discretisation error ~0.1 %; asserted within 1 % (the issue
        // asks for 3 %).
        const int n = 31;
        ChainSpec c;
        c.spheres = n;
        const Section s = section_of(c);
        Simulation sim = make_chain(c);
        const double L = s.L_elem * (n - 1);
        sim.state.mass[n - 1] *= 0.5;
        sim.state.dof[0] = kFixAll;
        for (int k = 0; k < n; ++k) sim.state.v[k].x() = 1e-3 * std::sin(M_PI / 2 * k / (n - 1));
        sim.initialize();
        const double rho_l = sim.state.mass[1] / s.L_elem;
        const double f_ref = 1.0 / (4 * L) * std::sqrt(s.E * s.A / rho_l);
        std::vector<double> u;
        const int steps = static_cast<int>(4.5 / f_ref / sim.dt());
        for (int k = 0; k < steps; ++k) {
            sim.step();
            u.push_back(sim.state.x[n - 1].x() - L);
        }
        INFO("f " << 1.0 / mean_period(u, sim.dt()) << " Hz against " << f_ref);
        CHECK(1.0 / mean_period(u, sim.dt()) == Approx(f_ref).epsilon(0.01));
    }
}
