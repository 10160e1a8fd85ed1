// Rate-dependent bond damping (BondMaterial::damping_ratio): a free two-sphere bond vibrating axially
// decays at the closed-form rate of a damped oscillator with damping ratio zeta, and the energy it
// loses is booked as bond damping.
#include "core/simulation.h"

#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

using namespace stalk;

namespace {

struct Decay {
    std::vector<double> peaks;  ///< successive maxima of the elongation [m]
    double period = 0;          ///< mean time between maxima [s]
    EnergyAccount energy;
};

/// Two free spheres, one bond along x, opposite initial velocities along the bond; records the maxima of
/// the elongation L - L0 (parabolic interpolation of the three samples around each maximum).
Decay vibrate(double zeta, int n_peaks) {
    Simulation sim;
    const double R = 1e-3;
    sim.state.add_sphere(Vec3::Zero(), R, 1000.0);
    sim.state.add_sphere(Vec3(2 * R, 0, 0), R, 1000.0);
    BondMaterial mat;
    mat.damping_ratio = zeta;
    sim.bonds.add(sim.state, 0, 1, mat, BondLimits{});
    sim.options.contacts = false;
    sim.options.time_step_fraction = 0.05;
    sim.state.v[0] = Vec3(-0.01, 0, 0);
    sim.state.v[1] = Vec3(0.01, 0, 0);
    sim.initialize();
    const double L0 = sim.bonds.section[0].L0;
    Decay d;
    std::vector<double> t_peaks;
    double u2 = 0, u1 = 0, t1 = 0;
    for (std::size_t k = 0; static_cast<int>(d.peaks.size()) < n_peaks && k < 10000000; ++k) {
        sim.step();
        const double u = (sim.state.x[1] - sim.state.x[0]).norm() - L0;
        if (k >= 2 && u1 > u2 && u1 >= u && u1 > 0) {
            const double den = u2 - 2 * u1 + u;
            const double off = den != 0 ? 0.5 * (u2 - u) / den : 0.0;
            d.peaks.push_back(u1 - 0.25 * (u2 - u) * off);
            t_peaks.push_back(t1 + off * sim.dt());
        }
        u2 = u1;
        u1 = u;
        t1 = sim.time();
    }
    if (t_peaks.size() > 1) d.period = (t_peaks.back() - t_peaks.front()) / static_cast<double>(t_peaks.size() - 1);
    d.energy = sim.update_energy();
    return d;
}

}  // namespace

TEST_CASE("bond damping: axial vibration of a bonded pair decays with log decrement 2 pi zeta / sqrt(1 - zeta^2)",
          "[bond][damping]") {
    for (double zeta : {0.02, 0.1}) {
        const Decay d = vibrate(zeta, 6);
        REQUIRE(d.peaks.size() == 6);
        const double delta = std::log(d.peaks.front() / d.peaks.back()) / 5.0;
        const double expect = 2 * M_PI * zeta / std::sqrt(1 - zeta * zeta);
        INFO("zeta " << zeta << ": log decrement " << delta << ", closed form " << expect);
        // explicit leapfrog with the dashpot on the half-step velocity: O((omega dt)^2) off, omega dt ~ 0.1 here
        CHECK(delta == Approx(expect).epsilon(0.01));
        // damped period 2 pi / (omega sqrt(1 - zeta^2)), omega^2 = k / m_red
        Simulation probe;
        probe.state.add_sphere(Vec3::Zero(), 1e-3, 1000.0);
        const double m = probe.state.mass[0];
        BondMaterial mat;
        const BondSection s = make_bond_section(mat, 1e-3, 1e-3, 2e-3, m, m, 1, 1);
        const double omega = std::sqrt(s.k_axial / (0.5 * m));
        CHECK(d.period == Approx(2 * M_PI / (omega * std::sqrt(1 - zeta * zeta))).epsilon(0.01));
        // the lost energy is in the bond damping account
        CHECK(d.energy.bond_damping > 0.5 * d.energy.initial);
        // the account integrates the dashpot power with the half-step velocities: 1.2 % off at zeta 0.1
        CHECK(d.energy.relative_balance_error() < 0.02);
    }
    // without damping the amplitude is kept
    const Decay free = vibrate(0.0, 6);
    CHECK(free.peaks.back() == Approx(free.peaks.front()).epsilon(1e-3));
    CHECK(free.energy.bond_damping == 0.0);
}

TEST_CASE("bond damping: the critical step accounts for the dashpots, so heavily damped chains stay stable",
          "[bond][damping][stability]") {
    // Leapfrog with a dashpot on a mode w is stable only for dt < 2/w (sqrt(1 + zeta^2) - zeta) (0.74 of the
    // undamped 2/w at zeta 0.3, 0.41 at zeta 1). Before session 6 the estimate ignored the dashpots, and the
    // example study's bond damping 0.3 blew up at step 100 with the bending test's 0.45 of that estimate.
    auto chain = [](double zeta, double fraction) {
        Simulation sim;
        const double R = 1e-3;
        const int n = 12;
        for (int p = 0; p < n; ++p) sim.state.add_sphere(Vec3(2 * R * p, 0, 0), R, 1000.0);
        BondMaterial mat;
        mat.damping_ratio = zeta;
        for (int p = 0; p + 1 < n; ++p) sim.bonds.add(sim.state, p, p + 1, mat, BondLimits{});
        sim.options.contacts = false;
        sim.options.time_step_fraction = fraction;
        // alternating velocities (the highest modes) in every direction, and spins
        for (int p = 0; p < n; ++p) {
            const double sgn = p % 2 ? 1.0 : -1.0;
            sim.state.v[p] = sgn * Vec3(0.01, 0.007, -0.005);
            sim.state.w[p] = sgn * Vec3(3.0, -5.0, 4.0);
        }
        sim.initialize();
        const double e0 = sim.update_energy().initial;
        double worst = 0;
        for (int k = 0; k < 4000; ++k) {
            sim.step();
            if (k % 100 == 99) {
                const EnergyAccount e = sim.update_energy();
                worst = std::max(worst, (e.kinetic + e.bond_strain) / e0);
            }
        }
        return std::pair{sim.dt(), worst};
    };
    // the two-sphere axial mode: the estimate must not exceed its exact damped limit
    for (double zeta : {0.3, 1.0}) {
        Simulation pair;
        pair.state.add_sphere(Vec3::Zero(), 1e-3, 1000.0);
        pair.state.add_sphere(Vec3(2e-3, 0, 0), 1e-3, 1000.0);
        BondMaterial mat;
        mat.damping_ratio = zeta;
        pair.bonds.add(pair.state, 0, 1, mat, BondLimits{});
        pair.options.contacts = false;
        const double omega = std::sqrt(pair.bonds.section[0].k_axial / (0.5 * pair.state.mass[0]));
        const double exact = 2.0 / omega * (std::sqrt(1 + zeta * zeta) - zeta);
        INFO("zeta " << zeta << ": estimate " << pair.estimate_time_step().bonds << " s, axial limit " << exact << " s");
        CHECK(pair.estimate_time_step().bonds <= exact * (1 + 1e-12));
        // and not needlessly small (every damped run pays for it): the estimate bounds all of the pair's
        // modes, whose highest (the spheres' rotations against each other, damped through the shear
        // dashpot's lever arm) lies above the axial one, so it is a fraction of the axial limit: measured
        // 0.85 at zeta 0.3 and 0.65 at zeta 1 with the network's own limit (critical_step.h; the per-particle
        // bound alone gave 0.59 and 0.38); at least 0.5 (a step halved by mistake would fail)
        CHECK(pair.estimate_time_step().bonds >= 0.5 * exact);
    }
    // a damped chain at 0.95 of the estimate loses energy (the dashpots only remove it); with the undamped
    // estimate, 0.95 x 2/w exceeds the damped limit (the example study's bond damping 0.3 blew up at step
    // 100 that way in session 6; the engine now refuses a step above its estimate, so that run cannot be
    // repeated here)
    for (double zeta : {0.3, 1.0}) {
        const auto [dt, worst] = chain(zeta, 0.95);
        INFO("zeta " << zeta << ": largest (kinetic + strain) / initial " << worst);
        CHECK(std::isfinite(worst));
        CHECK(worst <= 1.0 + 1e-9);
        // the damping shortens the step: at zeta 1 the bound is at most 0.5 of the undamped one
        const auto [dt0, w0] = chain(0.0, 0.95);
        // undamped near the limit the energy read at the half-step velocities swings by up to
        // 1/(1 - (w dt/2)^2) ~ 10 without growing (leapfrog keeps a modified energy); a blow-up grows
        // exponentially to many orders of magnitude within these 4000 steps
        CHECK(w0 < 100.0);
        if (zeta == 1.0) CHECK(dt <= 0.5 * dt0);
    }
}
