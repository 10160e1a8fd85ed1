// Post-peak bond softening (BondMaterial::softening): the damage law on the packed kernel path
// (BondSet::apply) against the closed form and against the scalar reference law
// (timoshenko_bond_loads + soften_bond_loads); softening 0 is today's brittle failure; results do not
// depend on the thread count.
#include "core/bond_kernel.h"
#include "core/bond_set.h"
#include "core/lab.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <cmath>
#include <vector>

using namespace stalk;

namespace {

struct PullResult {
    std::vector<double> u, force;  ///< elongation [m], axial force on j pulling it back [N]
    double u_break = NAN;          ///< elongation at the step the bond broke
    std::size_t break_step = 0;
    BreakMode mode = BreakMode::None;
    double max_scalar_diff = 0;    ///< largest |kernel - scalar reference| force / peak force
    double dissipated = 0;         ///< sum of last_broken_energy over the pull [J]
};

constexpr double kR = 1e-3;
constexpr double kSigmaT = 10e6;  // tensile strength [Pa]; compression and shear far stronger

/// One bond between two spheres along x; particle j is moved away at a constant elongation per step
/// `du` (positions set directly: a kinematic pull, no dynamics), starting at half a step.
PullResult pull(double softening, double du, std::size_t max_steps) {
    ParticleState s;
    s.add_sphere(Vec3::Zero(), kR, 1000.0);
    s.add_sphere(Vec3(2 * kR, 0, 0), kR, 1000.0);
    BondMaterial mat;  // E = 1 GPa
    mat.softening = softening;
    const BondLimits lim{1e12, kSigmaT, 1e12};
    BondSet bonds;
    bonds.add(s, 0, 1, mat, lim);
    const Vec3 xj0 = s.x[1];
    const double F_peak = kSigmaT * bonds.section[0].A;
    PullResult r;
    BondDamage hist;
    for (std::size_t k = 0; k < max_steps; ++k) {
        const double u = (static_cast<double>(k) + 0.5) * du;
        s.x[1] = xj0 + Vec3(u, 0, 0);
        for (std::size_t p = 0; p < 2; ++p) s.f[p].setZero(), s.t[p].setZero();
        // scalar reference on the same kinematics
        const BondKinematics kin{s.x[0], s.x[1], s.q[0], s.q[1], s.v[0], s.v[1], s.w[0], s.w[1], bonds.ref_i[0], bonds.ref_j[0]};
        const BondLoads ref = soften_bond_loads(timoshenko_bond_loads(kin, bonds.section[0], lim, mat.tension_criterion),
                                                softening, hist);
        const std::size_t n = bonds.apply(s, static_cast<double>(k));
        r.dissipated += bonds.last_broken_energy();
        r.max_scalar_diff = std::max(r.max_scalar_diff, (s.f[1] - ref.force_on_j).norm() / F_peak);
        r.u.push_back(u);
        r.force.push_back(-s.f[1].x());
        if (n > 0) {
            REQUIRE(ref.mode != BreakMode::None);  // the reference breaks at the same step
            r.u_break = u;
            r.break_step = k;
            r.mode = bonds.breaks.back().mode;
            break;
        }
        REQUIRE(ref.mode == BreakMode::None);
    }
    return r;
}

double trapezoid(const std::vector<double>& x, const std::vector<double>& y) {
    double a = 0;
    for (std::size_t k = 1; k < x.size(); ++k) a += 0.5 * (y[k] + y[k - 1]) * (x[k] - x[k - 1]);
    return a;
}

}  // namespace

TEST_CASE("softening: one bond pulled in tension softens linearly to zero at (1 + s) times the peak elongation",
          "[bond][softening]") {
    BondMaterial mat;
    const double A = M_PI * kR * kR, L0 = 2 * kR;
    const double F_peak = kSigmaT * A;
    const double u_peak = kSigmaT * L0 / mat.youngs_modulus;  // sigma_T / E strain
    for (double soft : {0.5, 2.0}) {
        const std::size_t steps_to_peak = 1000;
        const double du = u_peak / steps_to_peak;
        const PullResult r = pull(soft, du, 100 * steps_to_peak);
        INFO("softening " << soft);
        REQUIRE(std::isfinite(r.u_break));
        // (a) the kernel path agrees with the scalar reference law at every step
        CHECK(r.max_scalar_diff < 1e-12);
        // (b) linear rise to the strength, then linear fall: F = F_p (1 - (u/u_p - 1)/s)
        double fmax = 0, worst = 0;
        for (std::size_t k = 0; k < r.u.size(); ++k) {
            const double x = r.u[k] / u_peak;
            const double expect = x <= 1 ? F_peak * x : F_peak * std::max(0.0, 1.0 - (x - 1.0) / soft);
            worst = std::max(worst, std::abs(r.force[k] - expect) / F_peak);
            fmax = std::max(fmax, r.force[k]);
        }
        CHECK(worst < 1e-9);
        CHECK(fmax == Approx(F_peak).epsilon(1.0 / steps_to_peak));
        // (c) the break: where d reaches 1, at (1 + s) u_p (to the step), with the mode that first reached 1
        CHECK(std::abs(r.u_break - (1 + soft) * u_peak) <= du);
        CHECK(r.force.back() == 0.0);
        CHECK(r.mode == BreakMode::Tension);
        // (d) area under the curve = fracture energy (1 + s) F_p u_p / 2 = (1 + s) sigma_T^2/(2E) A L0
        // (F_p u_p / 2 = sigma_T^2 / (2E) A L0: the two forms are the same number by definition of F_p, u_p)
        const double G = (1 + soft) * 0.5 * F_peak * u_peak;
        const double work = trapezoid(r.u, r.force) + 0.5 * r.force.front() * r.u.front();  // + the first half step
        INFO("work " << work << " J, closed form " << G << " J");
        CHECK(work == Approx(G).epsilon(0.01));
        // (e) the energy account: everything the bond took is dissipated by the damage when it breaks
        CHECK(r.dissipated == Approx(work).epsilon(0.01));
    }
}

TEST_CASE("softening 0 is today's brittle failure: break at the first step with stress ratio >= 1", "[bond][softening]") {
    BondMaterial mat;
    const double u_peak = kSigmaT * 2 * kR / mat.youngs_modulus;
    const double du = u_peak / 1000;
    const PullResult r = pull(0.0, du, 10000);
    REQUIRE(std::isfinite(r.u_break));
    CHECK(r.break_step == 1000);  // u = 1000.5 du: the first sample past the peak (u = 999.5 du is below)
    CHECK(r.mode == BreakMode::Tension);
    // the breaking bond still acts in its step (brittle law: loads at failure)
    CHECK(r.force.back() == Approx(kSigmaT * M_PI * kR * kR * 1000.5 / 1000).epsilon(1e-9));
    CHECK(r.max_scalar_diff < 1e-12);
}

TEST_CASE("softening: a damaged bond unloads along the secant and never heals", "[bond][softening]") {
    ParticleState s;
    s.add_sphere(Vec3::Zero(), kR, 1000.0);
    s.add_sphere(Vec3(2 * kR, 0, 0), kR, 1000.0);
    BondMaterial mat;
    mat.softening = 1.0;
    BondSet bonds;
    bonds.add(s, 0, 1, mat, BondLimits{1e12, kSigmaT, 1e12});
    const double u_peak = kSigmaT * 2 * kR / mat.youngs_modulus, F_peak = kSigmaT * M_PI * kR * kR;
    const Vec3 xj0 = s.x[1];
    auto force_at = [&](double u) {
        s.x[1] = xj0 + Vec3(u, 0, 0);
        for (std::size_t p = 0; p < 2; ++p) s.f[p].setZero(), s.t[p].setZero();
        bonds.apply(s, 0.0);
        return -s.f[1].x();
    };
    CHECK(force_at(1.5 * u_peak) == Approx(0.5 * F_peak).epsilon(1e-12));  // kappa = 1.5, (1-d) = 1/3
    CHECK(bonds.damage(0) == Approx(2.0 / 3.0).epsilon(1e-12));
    CHECK(force_at(0.75 * u_peak) == Approx(0.25 * F_peak).epsilon(1e-12));  // secant: (1/3) k u
    CHECK(force_at(1.2 * u_peak) == Approx(0.4 * F_peak).epsilon(1e-12));   // reloading below kappa: secant
    CHECK(bonds.damage(0) == Approx(2.0 / 3.0).epsilon(1e-12));             // no healing, no growth
    CHECK(bonds.damage_history(0).first_mode == BreakMode::Tension);
    CHECK(bonds.intact[0] == 1);
    CHECK(bonds.stress_ratio(0) == Approx(0.4).epsilon(1e-12));  // current stress / strength
}

TEST_CASE("softening: lab bending with softening bonds is bitwise independent of the thread count", "[bond][softening]") {
    SpecimenSpec spec;
    spec.length = 0.040;
    spec.mass *= 0.040 / 0.1239;
    MaterialSpec mat;
    mat.bond.softening = 1.0;
    mat.strength.mean_compressive = mat.strength.mean_tensile = mat.strength.mean_shear = 1e6;  // damage early
    mat.strength.cov_compressive = mat.strength.cov_tensile = mat.strength.cov_shear = 0.3;
    BendingProtocol p;
    p.span = 0.030;
    p.speed = 1.0;  // short: ~1000 steps (two threads on a shared machine are slow)
    p.end_displacement = 0.5e-3;
    p.sample_every = 2e-5;
    std::vector<TestRun> runs;
    for (int threads : {1, 2}) {
        omp_set_num_threads(threads);
        runs.push_back(run_bending(spec, mat, p, 3));
    }
    omp_set_num_threads(1);
    REQUIRE(runs[0].curve.size() == runs[1].curve.size());
    for (std::size_t k = 0; k < runs[0].curve.size(); ++k) CHECK(runs[0].curve[k].force == runs[1].curve[k].force);
    REQUIRE(runs[0].breaks.size() == runs[1].breaks.size());
    for (std::size_t k = 0; k < runs[0].breaks.size(); ++k) {  // the break lists, entry by entry
        const BreakEvent &a = runs[0].breaks[k], &b = runs[1].breaks[k];
        CHECK(a.bond == b.bond);
        CHECK(a.time == b.time);
        CHECK(a.mode == b.mode);
        CHECK(a.stress_ratio == b.stress_ratio);
    }
    CHECK(runs[0].energy.broken_bonds == runs[1].energy.broken_bonds);  // the damage dissipation too
    INFO(runs[0].breaks.size() << " bonds broke, " << runs[0].steps << " steps");
    CHECK(!runs[0].breaks.empty());  // the damage law was exercised up to failure
    // the energy account stays closed with the damage dissipation (in broken_bonds)
    CHECK(runs[0].energy.relative_balance_error() < 0.02);
}
