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
