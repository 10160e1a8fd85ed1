// The damped critical time step (core/critical_step.h) against the dense eigenvalues of the same
// linearised network, the leapfrog's amplification matrix on either side of that limit, and the engine
// itself run on either side of it (with local and viscous damping, and on a rigidly rotated specimen, so
// that orientations other than the identity are exercised).
#include "core/critical_step.h"
#include "core/lab.h"
#include "core/simulation.h"
#include "core/specimen.h"
#include "specimen_fixtures.h"

#include <catch2/catch.hpp>

#include <Eigen/Dense>

#include <cmath>
#include <vector>

using namespace stalk;

namespace {

/// A short ring18 specimen (4 sections, 72 spheres) with bond damping ratio zeta, local damping alpha and
/// viscous damping eta [1/s]; `rotated`: turned rigidly about an oblique axis (positions and orientations;
/// the bonds' frames are fixed in the bodies, so they stay unstrained).
Simulation damped_specimen(double zeta, double alpha = 0, double eta = 0, bool rotated = false) {
    const SpecimenSpec spec = testing::short_specimen(0.009);
    MaterialSpec m;
    m.bond.damping_ratio = zeta;
    Simulation sim;
    build_specimen(spec, m.bond, m.strength, 1, sim);
    sim.options.contacts = false;
    sim.options.local_damping = alpha;
    sim.options.viscous_damping = eta;
    if (rotated) {
        const Quat r(Eigen::AngleAxisd(1.1, Vec3(0.3, -0.5, 0.8).normalized()));
        for (std::size_t p = 0; p < sim.state.size(); ++p) {
            sim.state.x[p] = r * sim.state.x[p];
            sim.state.q[p] = r * sim.state.q[p];
        }
    }
    return sim;
}

struct Dense {
    Eigen::MatrixXd K, C;
};

/// The operator assembled column by column on unit vectors (symmetric parts).
Dense assemble(const Simulation& sim) {
    const std::size_t m = 6 * sim.state.size();
    Dense d{Eigen::MatrixXd::Zero(m, m), Eigen::MatrixXd::Zero(m, m)};
    std::vector<double> u(m, 0.0), y, z;
    for (std::size_t k = 0; k < m; ++k) {
        u[k] = 1.0;
        damped_bond_operator(sim.state, sim.bonds, u, y, z);
        for (std::size_t r = 0; r < m; ++r) {
            d.K(r, k) = y[r];
            d.C(r, k) = z[r];
        }
        u[k] = 0.0;
    }
    return d;
}

/// Largest eigenvalue of the step's operator (1 + alpha)(dt^2 K + 2 dt C) + 2 dt eta (mass-scaled).
double lambda_max(const Dense& d, double dt, double alpha = 0, double eta = 0) {
    const Eigen::MatrixXd A = (1 + alpha) * (dt * dt * d.K + 2 * dt * d.C) +
                              2 * dt * eta * Eigen::MatrixXd::Identity(d.K.rows(), d.K.rows());
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (A + A.transpose()), Eigen::EigenvaluesOnly);
    return es.eigenvalues().maxCoeff();
}

/// The largest dt with lambda_max <= 4, by bisection on the whole space's eigenvalues (lambda_max grows
/// with dt).
double dense_limit(const Dense& d, double hi, double alpha = 0, double eta = 0) {
    double lo = 0;
    while (lambda_max(d, hi, alpha, eta) < 4) hi *= 2;
    for (int k = 0; k < 60; ++k) {
        const double mid = 0.5 * (lo + hi);
        (lambda_max(d, mid, alpha, eta) < 4 ? lo : hi) = mid;
    }
    return lo;
}

/// The engine run at time step dt (unchecked) for `steps` steps from alternating velocities and spins
/// (every mode, the highest strongest): the largest (kinetic + strain) / initial energy, INFINITY once it
/// blew up (the engine's own runaway check, or a ratio above 1e6).
double worst_energy_ratio(double zeta, double alpha, double eta, bool rotated, double dt, int steps) {
    Simulation sim = damped_specimen(zeta, alpha, eta, rotated);
    for (std::size_t p = 0; p < sim.state.size(); ++p) {
        const double sgn = p % 2 ? 1.0 : -1.0;
        sim.state.v[p] = sgn * Vec3(0.01, -0.007, 0.005);
        sim.state.w[p] = sgn * Vec3(3.0, 5.0, -4.0);
    }
    sim.initialize();
    sim.set_time_step_unchecked(dt);
    const double e0 = sim.update_energy().initial;
    double worst = 0;
    try {
        for (int k = 0; k < steps; ++k) {
            sim.step();
            if (k % 50 == 49) {
                const EnergyAccount e = sim.update_energy();
                const double r = (e.kinetic + e.bond_strain) / e0;
                worst = std::isfinite(r) ? std::max(worst, r) : INFINITY;
                if (!(worst <= 1e6)) return INFINITY;
            }
        }
    } catch (const SimulationBlowUp&) {
        return INFINITY;
    }
    return worst;
}

}  // namespace

TEST_CASE("damped critical step: the operator is symmetric and matches the dense limit", "[critical_step]") {
    for (double zeta : {0.1, 0.7, 2.0}) {
        Simulation sim = damped_specimen(zeta);
        const Dense d = assemble(sim);
        // K and C of a linear elastic network with dashpots on relative velocities are symmetric; the
        // columns come from central differences (K: ~1e-10 relative round-off) and from the linear dashpots
        const double ks = (d.K - d.K.transpose()).cwiseAbs().maxCoeff() / d.K.cwiseAbs().maxCoeff();
        const double cs = (d.C - d.C.transpose()).cwiseAbs().maxCoeff() / d.C.cwiseAbs().maxCoeff();
        INFO("zeta " << zeta << ": asymmetry K " << ks << ", C " << cs);
        CHECK(ks < 1e-6);
        CHECK(cs < 1e-9);
        const TimeStepEstimate est = sim.estimate_time_step();
        const double exact = dense_limit(d, est.bonds_bound);
        const DampedStepEstimate it = damped_bond_critical_step(sim.state, sim.bonds);
        INFO("per-particle bound " << est.bonds_bound << " s, iteration " << it.dt << " s (" << it.iterations
                                   << " iterations), dense " << exact << " s, estimate " << est.bonds << " s");
        // the per-particle bound is safe (a rigorous bound), and far below the limit with damping
        CHECK(est.bonds_bound <= exact);
        // a Krylov subspace's largest eigenvalue is at most the whole space's: the iteration's step is at or
        // above the limit (1e-9: the bisections' resolution), and close to it (measured: to 4e-5 relative;
        // 1e-3 is a twentieth of the margin the engine takes off it)
        CHECK(it.dt >= exact * (1 - 1e-9));
        CHECK(it.dt <= exact * (1 + 1e-3));
        // the engine's step: at most the limit, and within 2 margins of it unless capped at the undamped bound
        const double undamped = damped_specimen(0.0).estimate_time_step().bonds;
        CHECK(est.bonds <= exact);
        CHECK(est.bonds <= undamped);
        CHECK(est.bonds >= std::min(exact / (1 + 2 * kDampedStepMargin), undamped));
        if (zeta == 0.7) {
            // the limit is the leapfrog's: with the dashpot at the lagged velocity, v' = v - dt M^-1 (K x + C v),
            // x' = x + dt v', the amplification matrix's spectral radius is <= 1 below it and > 1 above
            const Eigen::Index m = d.K.rows();
            auto radius = [&](double dt) {
                const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(m, m);
                const Eigen::MatrixXd Vx = -dt * d.K, Vv = I - dt * d.C;  // mass-scaled coordinates
                Eigen::MatrixXd T(2 * m, 2 * m);
                T << I + dt * Vx, dt * Vv, Vx, Vv;
                return Eigen::EigenSolver<Eigen::MatrixXd>(T, false).eigenvalues().cwiseAbs().maxCoeff();
            };
            const double r_below = radius(0.99 * exact), r_above = radius(1.02 * exact);
            INFO("spectral radius at 0.99 and 1.02 of the limit: " << r_below << ", " << r_above);
            // (the free specimen's six rigid-body modes are a Jordan block at 1, which a dense eigensolver
            // returns as 1 +- sqrt(machine epsilon): measured 1 + 4e-9)
            CHECK(r_below <= 1 + 1e-6);
            CHECK(r_above > 1 + 1e-3);
        }
    }
}

TEST_CASE("damped critical step: with local and viscous damping, and on a rotated specimen", "[critical_step]") {
    struct Case {
        double zeta, alpha, eta;
        bool rotated;
    };
    // eta 3e5 1/s: 2 dt eta about 0.5 at the limit, a visible share of the operator
    for (const Case c : {Case{0.7, 0.0, 0.0, false}, Case{0.3, 0.7, 0.0, false}, Case{0.7, 0.0, 3e5, false},
                         Case{0.7, 0.0, 0.0, true}}) {
        const Simulation sim = damped_specimen(c.zeta, c.alpha, c.eta, c.rotated);
        const Dense d = assemble(sim);
        const double exact = dense_limit(d, sim.estimate_time_step().bonds_bound, c.alpha, c.eta);
        const DampedStepEstimate it = damped_bond_critical_step(sim.state, sim.bonds, c.eta, c.alpha);
        const double est = sim.estimate_time_step().bonds;
        INFO("zeta " << c.zeta << ", alpha " << c.alpha << ", eta " << c.eta << (c.rotated ? ", rotated" : "")
                     << ": dense " << exact << " s, iteration " << it.dt << " s, engine estimate " << est << " s");
        CHECK(it.dt >= exact * (1 - 1e-9));
        CHECK(it.dt <= exact * (1 + 1e-3));  // measured: at most 5e-4 (the rotated case; the others 2e-5)
        CHECK(est <= exact);
        if (c.rotated) {
            // a rigid rotation changes nothing: the dense limit of the specimen as built (1e-8: the central
            // differences' round-off, ~1e-10 of the loads; measured equal to the printed 6 digits)
            const Simulation built = damped_specimen(c.zeta);
            CHECK(exact == Approx(dense_limit(assemble(built), built.estimate_time_step().bonds_bound)).epsilon(1e-8));
        }
        // the engine itself, excited in every mode: at 0.98 of the dense limit it only loses energy (the
        // dashpots and the local damping only take energy out); at 1.05 of it the highest mode grows until
        // the runaway check stops it (measured within 1000-2000 steps)
        const double below = worst_energy_ratio(c.zeta, c.alpha, c.eta, c.rotated, 0.98 * exact, 4000);
        const double above = worst_energy_ratio(c.zeta, c.alpha, c.eta, c.rotated, 1.05 * exact, 4000);
        INFO("worst energy ratio at 0.98 of the limit " << below << ", at 1.05 " << above);
        CHECK(below <= 1.0 + 1e-6);
        CHECK(!std::isfinite(above));
    }
}

TEST_CASE("critical step without bond damping: the options' local and viscous damping are in the bound",
          "[critical_step]") {
    // Without bond dashpots the engine takes the per-particle (Gershgorin) bound; before session 17 it left
    // the options' damping out, and a run at alpha 0.7 with fraction 1 blew up (the default specimen: stable
    // at 2.5 us, blown up at 2.9 us, bound 3.08 us). Now: (1 + alpha) lam dt^2 + 2 eta dt <= 4 per particle.
    struct Case {
        double alpha, eta;
    };
    for (const Case c : {Case{0.7, 0.0}, Case{0.0, 3e5}, Case{0.7, 3e5}}) {
        const Simulation sim = damped_specimen(0.0, c.alpha, c.eta);
        const Dense d = assemble(sim);
        const double est = sim.estimate_time_step().bonds;
        const double exact = dense_limit(d, est, c.alpha, c.eta);
        const double plain = damped_specimen(0.0).estimate_time_step().bonds;  // no damping at all
        const DampedStepEstimate it = damped_bond_critical_step(sim.state, sim.bonds, c.eta, c.alpha);
        INFO("alpha " << c.alpha << ", eta " << c.eta << ": dense " << exact << " s, engine estimate " << est
                      << " s, without damping " << plain << " s, iteration " << it.dt << " s");
        // the bound is rigorous (Gershgorin on the mass-scaled stiffness; for equal neighbour masses, as here)
        CHECK(est <= exact);
        // and not idle: the specimen's stiffest rows are nearly balanced (measured: 0.81-0.85 of the limit)
        CHECK(est >= 0.6 * exact);
        // the damping lowers it as one mode's condition says: by exactly 1/sqrt(1.7) for alpha 0.7 alone
        if (c.eta == 0) CHECK(est == Approx(plain / std::sqrt(1 + c.alpha)).epsilon(1e-12));
        CHECK(est < plain);
        // the Lanczos iteration (which the engine uses only with bond dashpots) finds the same limit
        CHECK(it.dt >= exact * (1 - 1e-9));
        CHECK(it.dt <= exact * (1 + 1e-3));
        // the engine, excited in every mode, at its own estimate (fraction 1): it only loses energy; at 1.05 of
        // the dense limit the highest mode grows (a stable damped run only loses energy; measured within the
        // 4000 steps: blown up at alpha 0.7 alone, 1.1e4 and 3.5e2 times the initial energy with eta, whose
        // damping slows the growth)
        const double at_estimate = worst_energy_ratio(0.0, c.alpha, c.eta, false, est, 4000);
        const double above = worst_energy_ratio(0.0, c.alpha, c.eta, false, 1.05 * exact, 4000);
        INFO("worst energy ratio at the estimate " << at_estimate << ", at 1.05 of the limit " << above);
        CHECK(at_estimate <= 1.0 + 1e-6);
        CHECK(above > 10.0);
    }
}
