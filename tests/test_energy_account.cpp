// The energy account of a simulation closes: work in = (stored - initial) + dissipated.
//   (a) cantilever chain, tip force applied suddenly, local damping: the static end state also has a
//       closed form (work = F delta, strain = F delta / 2, dissipated = F delta / 2);
//   (b) free chain vibrating without damping: kinetic + bond strain energy is conserved;
//   (c) a bonded tube crushed between two plates until bonds break and contacts form.
#include "core/bond_strength.h"
#include "tests/beam_fixtures.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <vector>

using namespace stalk;
using namespace stalk::testing;

namespace {
// Small systems: OpenMP fork/join per loop costs more than the work. Results do not depend on the
// thread count (test_determinism), so one thread checks the same account.
const int kSingleThread = [] {
    omp_set_num_threads(1);
    return 1;
}();
}  // namespace

TEST_CASE("energy account of a cantilever under a suddenly applied tip force closes", "[energy][bond]") {
    ChainSpec c;
    c.spheres = 10;
    Simulation sim = make_chain(c);
    sim.state.dof[0] = kFixAll;  // clamped root
    const std::size_t tip = c.spheres - 1;
    const Section s = section_of(c);
    const double L = s.L_elem * (c.spheres - 1);
    // Force giving a small tip deflection (1e-3 of the length): linear regime.
    const double delta_pred = 1e-3 * L;
    const double F = delta_pred * 3 * s.E * s.I / (L * L * L);
    sim.state.f_external[tip] = Vec3(0, 0, -F);
    sim.options.local_damping = 0.1;
    sim.initialize();
    relax(sim, 1e-14);
    const EnergyAccount& e = sim.update_energy();
    const double delta = -sim.state.x[tip].z();  // measured tip deflection
    INFO("work " << e.work_external << " J, strain " << e.bond_strain << " J, dissipated " << e.dissipated()
                 << " J, relative balance error " << e.relative_balance_error());
    // The account itself (issue: 1 %).
    CHECK(e.relative_balance_error() < 0.01);
    // Independent closed forms of the static end state (a constant force on a linear spring):
    // work of the constant force = F delta; stored = F delta / 2; the rest was dissipated.
    // Tolerances: leapfrog work sums use mid-step velocities, an O(dt) offset of ~1e-6 relative; the
    // 1 % of the issue is generous. delta itself is measured, so the beam model's accuracy does not enter.
    CHECK(e.work_external == Approx(F * delta).epsilon(0.01));
    CHECK(e.bond_strain == Approx(0.5 * F * delta).epsilon(0.01));
    CHECK(e.local_damping == Approx(0.5 * F * delta).epsilon(0.01));
    CHECK(e.kinetic < 1e-10 * e.bond_strain);  // relaxed
}

TEST_CASE("a free chain vibrating without damping conserves kinetic + strain energy", "[energy][bond]") {
    ChainSpec c;
    c.spheres = 20;
    Simulation sim = make_chain(c);
    // Transverse velocity profile with zero mean (no net translation) exciting the lowest bending modes.
    const int n = c.spheres;
    std::vector<double> prof(n);
    double mean = 0;
    for (int k = 0; k < n; ++k) mean += (prof[k] = std::cos(2 * M_PI * k / (n - 1))) / n;
    for (int k = 0; k < n; ++k) sim.state.v[k] = Vec3(0, 0, 0.01 * (prof[k] - mean));
    // The account's kinetic energy is the leapfrog half-step value (v at t + dt/2) and the strain energy
    // the whole-step one, so kinetic + strain fluctuates by O(omega dt) of the energy in each mode: 2 % at
    // the default 0.3 x critical step for a 10-sphere chain, 0.54 % for 20 spheres. 0.1 x critical
    // keeps it well inside 0.5 % while 1e4 steps still cover ~2.5 periods of the lowest bending mode.
    sim.options.time_step_fraction = 0.1;
    sim.initialize();
    const double E0 = sim.energy().initial;
    REQUIRE(E0 > 0);
    double max_dev = 0, max_strain = 0;
    for (int k = 0; k < 10000; ++k) {
        sim.step();
        const EnergyAccount& e = sim.update_energy();
        max_dev = std::max(max_dev, std::abs(e.kinetic + e.bond_strain - E0));
        max_strain = std::max(max_strain, e.bond_strain);
    }
    INFO("max |E - E0| / E0 = " << max_dev / E0 << ", max strain / E0 = " << max_strain / E0);
    // The motion is a real vibration (energy swaps between kinetic and strain) ...
    CHECK(max_strain > 0.5 * E0);
    // ... and the total is conserved (issue: 0.5 %).
    CHECK(max_dev < 0.005 * E0);
    CHECK(sim.energy().relative_balance_error() < 0.005);
}

TEST_CASE("free fall under gravity: the account closes and is not mistaken for a blow-up", "[energy][gravity]") {
    // Regression (a bug fixed in commit 17cb6bb): check_blow_up compared kinetic + strain energy with
    // runaway_factor x (initial + work_in + energy_floor) and ignored the energy released by gravity, so
    // a body starting at rest and falling was flagged as a runaway after ~0.05 s; it now counts it.
    Simulation sim;
    sim.state.add_sphere(Vec3::Zero(), 1e-3, 1000);
    sim.options.contacts = false;
    sim.options.gravity = Vec3(0, 0, -9.81);
    sim.options.time_step = 1e-4;  // no bonds, contacts or tools: the step must be given
    sim.initialize();
    REQUIRE_NOTHROW(sim.run_until(0.5));
    const EnergyAccount& e = sim.update_energy();
    // kinetic = -gravity_potential = m g^2 t^2 / 2 up to the half-step offset of v (O(dt/t) = 2e-4)
    CHECK(e.kinetic == Approx(0.5 * sim.state.mass[0] * std::pow(9.81 * 0.5, 2)).epsilon(1e-3));
    // Absolute error against the kinetic energy: relative_balance_error() is not usable here because its
    // scale, max(|work_in|, |stored|, ...), is ~0 when kinetic and gravity potential cancel (see report).
    CHECK(std::abs(e.balance_error()) < 1e-3 * e.kinetic);
}

namespace {

/// Sphere resting on a plane (static Hertz overlap, gravity), spinning about the plane normal.
Simulation spinning_sphere(double mu_r, double w0) {
    ContactMaterial m;
    m.restitution = 1.0;  // no dashpot: only rolling resistance acts
    m.friction = 0.3;
    m.rolling_friction = mu_r;
    const double R = 5e-3, rho = 1000, mass = rho * 4.0 / 3.0 * M_PI * R * R * R;
    const ContactPair pair = make_contact_pair(m, m, R, INFINITY, mass, INFINITY);
    const double d_eq = std::pow(3 * mass * 9.81 / (4 * pair.E_star * std::sqrt(R)), 2.0 / 3.0);
    Simulation sim;
    sim.state.add_sphere(Vec3(0, 0, R - d_eq), R, rho);
    sim.state.w[0] = Vec3(0, 0, w0);  // spin about the normal: the contact point does not slide
    sim.options.particle_material = m;
    sim.options.gravity = Vec3(0, 0, -9.81);
    sim.tools.push_back(make_plane("floor", Vec3::Zero(), Vec3::UnitZ(), m));
    return sim;
}

}  // namespace

TEST_CASE("rolling resistance decelerates a spinning sphere at mu_r N R / I", "[energy][contact][rolling]") {
    const double mu_r = 0.1, w0 = 50;
    Simulation sim = spinning_sphere(mu_r, w0);
    sim.initialize();
    sim.run_until(0.05);
    const double R = sim.state.radius[0], I = sim.state.inertia[0], N = sim.state.mass[0] * 9.81;
    // EDEM type A: |T| = mu_r N R_i (R_i = sphere radius), constant while spinning. The half-step w
    // and the static overlap (d/R ~ 1e-3 does not enter: the lever arm is R_i) leave ~1e-6.
    CHECK(sim.state.w[0].z() == Approx(w0 - mu_r * N * R / I * sim.time()).epsilon(1e-4));
}

TEST_CASE("the energy of rolling resistance is accounted", "[energy][contact][rolling]") {
    // Regression (fixed in commit 9d95dd2): the rolling torque's dissipation mu_r N R |w_rel| was not in the
    // account, so the spin energy vanished unaccounted; it is EnergyAccount::rolling_friction now.
    const double mu_r = 0.1, w0 = 50;
    Simulation sim = spinning_sphere(mu_r, w0);
    sim.initialize();
    const double E0 = sim.energy().initial;  // 1/2 I w0^2
    sim.run_until(0.2);                       // stops after I w0 / (mu_r N R) = 0.10 s
    const EnergyAccount& e = sim.update_energy();
    INFO("E0 " << E0 << " J, dissipated " << e.dissipated() << " J, balance error " << e.balance_error() << " J");
    CHECK(e.kinetic < 1e-6 * E0);  // stopped (chatter of +-mu_r N R dt / I about w = 0 remains)
    CHECK(e.dissipated() == Approx(E0).epsilon(0.01));
    CHECK(e.relative_balance_error() < 0.01);
}

namespace {

/// The crushed tube of test_determinism.cpp (6 rings of 12 spheres, ring + axial bonds, normal
/// strengths with CoV 0.5, seed 42, plates at 0.5 m/s each).
Simulation make_crushed_tube(const ContactMaterial& cm, std::uint64_t seed = 42) {
    Simulation sim;
    const int rings = 6, per_ring = 12;
    const double R = 1e-3, rc = R / std::sin(M_PI / per_ring);
    for (int r = 0; r < rings; ++r)
        for (int k = 0; k < per_ring; ++k) {
            const double a = 2 * M_PI * k / per_ring;
            sim.state.add_sphere(Vec3(rc * std::cos(a), rc * std::sin(a), 2 * R * r), R, 1000, r);
        }
    std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs;
    for (int r = 0; r < rings; ++r)
        for (int k = 0; k < per_ring; ++k) {
            const std::uint32_t p = r * per_ring + k;
            pairs.emplace_back(p, r * per_ring + (k + 1) % per_ring);
            if (r + 1 < rings) pairs.emplace_back(p, p + per_ring);
        }
    StrengthSpec spec;
    spec.mean_compressive = 30e6;
    spec.mean_tensile = 15e6;
    spec.mean_shear = 10e6;
    spec.cov_compressive = spec.cov_tensile = spec.cov_shear = 0.5;
    const std::vector<BondStrength> s = draw_bond_strengths(spec, seed, pairs.size());
    BondMaterial bm;
    for (std::size_t b = 0; b < pairs.size(); ++b)
        sim.bonds.add(sim.state, pairs[b].first, pairs[b].second, bm,
                      BondLimits{s[b].compressive, s[b].tensile, s[b].shear});
    sim.options.particle_material = cm;
    sim.options.contacts = true;
    const double y0 = rc + R;
    Tool lower = make_plane("lower", Vec3(0, -y0, 0), Vec3::UnitY(), cm);
    Tool upper = make_plane("upper", Vec3(0, y0, 0), -Vec3::UnitY(), cm);
    lower.programme = {MotionSegment{1.0, Vec3(0, 0.5, 0)}};
    upper.programme = {MotionSegment{1.0, Vec3(0, -0.5, 0)}};
    sim.tools = {lower, upper};
    return sim;
}

ContactMaterial tube_contact(double e, double mu, double mu_r) {
    ContactMaterial cm;
    cm.youngs_modulus = 1e9;  // the plates crush the rings rather than sink into the spheres
    cm.restitution = e;
    cm.friction = mu;
    cm.rolling_friction = mu_r;
    return cm;
}

struct TubeAccount {
    EnergyAccount final;
    double worst = 0;  ///< worst relative balance error over the run (sampled every 100 steps)
    std::size_t dynamic_breaks = 0;
};

TubeAccount crush_tube(const ContactMaterial& cm) {
    Simulation sim = make_crushed_tube(cm);
    sim.initialize();
    TubeAccount r;
    sim.run_until(
        3e-3, [&](const Simulation&) { r.worst = std::max(r.worst, sim.update_energy().relative_balance_error()); },
        100);
    r.final = sim.update_energy();
    r.dynamic_breaks = sim.bonds.breaks.size() - sim.initially_broken();
    return r;
}

}  // namespace

// The scenario of test_determinism.cpp. Tolerance 2 % (issue): what remains with a consistent account
// is first order in dt (forces at x_n, powers with v_{n-1/2}, contacts that snap in when a compressed
// bond breaks); the contact-specific cases isolate the contact terms.
TEST_CASE("energy account of a crushed tube: frictionless damped contacts", "[energy][contact][breakage]") {
    const TubeAccount r = crush_tube(tube_contact(0.5, 0.0, 0.0));
    INFO("relative balance error " << r.final.relative_balance_error() << " (worst " << r.worst << ")");
    REQUIRE(r.dynamic_breaks >= 5);
    REQUIRE(r.final.work_tools > 0);
    CHECK(r.final.relative_balance_error() < 0.02);
    CHECK(r.worst < 0.02);
}

TEST_CASE("energy account of a crushed tube: elastic frictional contacts", "[energy][contact][breakage]") {
    const TubeAccount r = crush_tube(tube_contact(1.0, 0.3, 0.0));
    INFO("relative balance error " << r.final.relative_balance_error() << " (worst " << r.worst << ")");
    REQUIRE(r.dynamic_breaks >= 5);
    CHECK(r.final.relative_balance_error() < 0.02);
    CHECK(r.worst < 0.02);
}

TEST_CASE("energy account of a crushed tube: damped frictional contacts", "[energy][contact][breakage]") {
    // Regression (fixed early in the project): in sliding, hertz_mindlin reset the spring to S_t |s| = mu N
    // although the trial force included the dashpot, and reported mu N |s_trial - s| / dt as friction
    // power, which counted energy stored in the spring as dissipated (then 11 % off). Tolerance of
    // these crushed-tube cases: 2 % (measured 0.25-0.74 % at the end, at most 0.92 % during the run).
    const TubeAccount r = crush_tube(tube_contact(0.5, 0.3, 0.0));
    INFO("relative balance error " << r.final.relative_balance_error() << " (worst " << r.worst << ")");
    REQUIRE(r.dynamic_breaks >= 5);
    CHECK(r.final.relative_balance_error() < 0.02);
    CHECK(r.worst < 0.02);
}

TEST_CASE("energy account of a crushed tube: full contact model with breaking", "[energy][contact][breakage]") {
    // Regression: both the friction power and the rolling resistance above (together 13 % off before
    // the fixes).
    const TubeAccount r = crush_tube(tube_contact(0.5, 0.3, 0.01));
    INFO("relative balance error " << r.final.relative_balance_error() << " (worst " << r.worst << ")");
    REQUIRE(r.dynamic_breaks >= 5);
    REQUIRE(r.final.work_tools > 0);
    CHECK(r.final.relative_balance_error() < 0.02);
    CHECK(r.worst < 0.02);
}
