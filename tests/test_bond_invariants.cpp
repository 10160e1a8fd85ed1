// Invariance and breakage of the Timoshenko bond: action = reaction, objectivity under large rigid
// rotations, conservation of momentum, and failure at the load the criteria predict.
#include "tests/beam_fixtures.h"

#include <catch2/catch.hpp>

using namespace stalk;
using namespace stalk::testing;

namespace {

/// Small bonded cluster: two rings of 6 spheres with ring, axial and diagonal bonds.
Simulation make_cluster() {
    Simulation sim;
    const double R = 1e-3, rc = R / std::sin(M_PI / 6);
    for (int ring = 0; ring < 2; ++ring)
        for (int k = 0; k < 6; ++k)
            sim.state.add_sphere(Vec3(rc * std::cos(k * M_PI / 3), rc * std::sin(k * M_PI / 3), 2 * R * ring), R, 1000);
    BondMaterial m;
    for (int ring = 0; ring < 2; ++ring)
        for (int k = 0; k < 6; ++k) {
            sim.bonds.add(sim.state, 6 * ring + k, 6 * ring + (k + 1) % 6, m, {});
            if (ring == 0) {
                sim.bonds.add(sim.state, k, 6 + k, m, {});
                sim.bonds.add(sim.state, k, 6 + (k + 1) % 6, m, {});
            }
        }
    sim.options.contacts = false;
    return sim;
}

Vec3 linear_momentum(const ParticleState& s) {
    Vec3 p = Vec3::Zero();
    for (std::size_t k = 0; k < s.size(); ++k) p += s.mass[k] * s.v[k];
    return p;
}
Vec3 angular_momentum(const ParticleState& s) {
    Vec3 l = Vec3::Zero();
    for (std::size_t k = 0; k < s.size(); ++k) l += s.mass[k] * s.x[k].cross(s.v[k]) + s.inertia[k] * s.w[k];
    return l;
}

}  // namespace

TEST_CASE("every bond's end loads balance (force and moment)", "[bond][invariant]") {
    Simulation sim = make_cluster();
    // deform arbitrarily: random-looking displacements and rotations
    for (std::size_t k = 0; k < sim.state.size(); ++k) {
        sim.state.x[k] += 1e-5 * Vec3(std::sin(3.0 * k), std::cos(5.0 * k), std::sin(7.0 * k + 1));
        sim.state.q[k] = Quat(Eigen::AngleAxisd(0.01 * std::cos(2.0 * k), Vec3(1, k, 2).normalized())) * sim.state.q[k];
        sim.state.v[k] = 0.1 * Vec3(std::cos(k), std::sin(2.0 * k), 0.3);
        sim.state.w[k] = 10.0 * Vec3(std::sin(k), 0.2, std::cos(3.0 * k));
    }
    for (double zeta : {0.0, 0.3}) {
        BondMaterial m;
        m.damping_ratio = zeta;
        for (std::size_t b = 0; b < sim.bonds.size(); ++b) {
            const auto i = sim.bonds.pi[b], j = sim.bonds.pj[b];
            const BondSection sec = make_bond_section(m, 1e-3, 1e-3, sim.bonds.section[b].L0, sim.state.mass[i],
                                                      sim.state.mass[j], sim.state.inertia[i], sim.state.inertia[j]);
            const BondKinematics k{sim.state.x[i], sim.state.x[j], sim.state.q[i], sim.state.q[j], sim.state.v[i],
                                   sim.state.v[j], sim.state.w[i], sim.state.w[j], sim.bonds.ref_i[b], sim.bonds.ref_j[b]};
            const BondLoads L = timoshenko_bond_loads(k, sec, {}, TensionCriterion::OuterFibre);
            const double fscale = L.force_on_j.norm() + 1e-30;
            const double mscale = fscale * sec.L0 + L.moment_on_i.norm();
            // forces: +f on j, -f on i by construction; moments about particle i must vanish:
            const Vec3 total_moment = L.moment_on_i + L.moment_on_j + (k.xj - k.xi).cross(L.force_on_j);
            CHECK(total_moment.norm() < 1e-12 * mscale);  // round-off of ~50 flops on O(1) numbers
            CHECK(fscale > 1e-3);  // the loads are not trivially zero
        }
    }
}

TEST_CASE("rigid rotation of 90 degrees about an oblique axis leaves no bond force", "[bond][invariant]") {
    Simulation sim = make_cluster();
    sim.initialize();
    const Vec3 axis = Vec3(1, 2, 3).normalized();
    const int steps = 20000;
    const Quat dq(Eigen::AngleAxisd(M_PI / 2 / steps, axis));
    const Eigen::Matrix3d dR = dq.toRotationMatrix();
    const Vec3 c = sim.state.x[3];
    for (int k = 0; k < steps; ++k)  // many small rotations: round-off accumulates in q and x
        for (std::size_t p = 0; p < sim.state.size(); ++p) {
            sim.state.x[p] = c + dR * (sim.state.x[p] - c);
            sim.state.q[p] = (dq * sim.state.q[p]).normalized();
        }
    for (std::size_t p = 0; p < sim.state.size(); ++p) sim.state.f[p].setZero(), sim.state.t[p].setZero();
    sim.bonds.apply(sim.state, 0);
    // Scale: the force of a bond strained by 1e-6.
    const double ref = sim.bonds.section[0].k_axial * 1e-6 * sim.bonds.section[0].L0;
    for (std::size_t b = 0; b < sim.bonds.size(); ++b) {
        // accumulated round-off of 2e4 rotations ~ 2e4 * 1e-16 = 2e-12 relative strain: 1e-6 of ref is generous
        CHECK(sim.bonds.loads_of(b).force_on_j.norm() < 1e-6 * ref);
        CHECK(sim.bonds.loads_of(b).moment_on_i.norm() < 1e-6 * ref * sim.bonds.section[0].L0);
    }
}

TEST_CASE("a free bonded cluster conserves linear and angular momentum", "[bond][invariant]") {
    Simulation sim = make_cluster();
    for (std::size_t k = 0; k < sim.state.size(); ++k) {
        sim.state.v[k] = 0.05 * Vec3(std::cos(1.3 * k), std::sin(2.1 * k), std::cos(0.7 * k + 2));
        sim.state.w[k] = 20.0 * Vec3(std::sin(k + 0.5), std::cos(1.7 * k), 0.3);
    }
    BondMaterial m;
    sim.initialize();
    const Vec3 p0 = linear_momentum(sim.state), l0 = angular_momentum(sim.state);
    double pscale = 0, lscale = 0;
    for (std::size_t k = 0; k < sim.state.size(); ++k) {
        pscale += sim.state.mass[k] * sim.state.v[k].norm();
        lscale += sim.state.mass[k] * sim.state.x[k].norm() * sim.state.v[k].norm() + sim.state.inertia[k] * sim.state.w[k].norm();
    }
    for (int k = 0; k < 10000; ++k) sim.step();
    // round-off: 1e4 steps x ~1e-16 per operation, relative to the sum of |momenta|
    CHECK((linear_momentum(sim.state) - p0).norm() < 1e-10 * pscale);
    CHECK((angular_momentum(sim.state) - l0).norm() < 1e-10 * lscale);
    // the bonds have no strength limits: a break here could only come from a non-finite stress
    CHECK(sim.bonds.intact_count() == sim.bonds.size());
}

namespace {
struct SingleBond {
    BondSection sec;
    BondKinematics k;
};
SingleBond single_bond() {
    BondMaterial m;
    SingleBond s;
    const double R = 1e-3, mass = 1e-5, I = 0.4 * mass * R * R;
    s.sec = make_bond_section(m, R, R, 2 * R, mass, mass, I, I);
    s.k = BondKinematics{Vec3::Zero(), Vec3(2 * R, 0, 0), Quat::Identity(), Quat::Identity(), Vec3::Zero(),
                         Vec3::Zero(), Vec3::Zero(), Vec3::Zero(), initial_bond_frame(Vec3::Zero(), Vec3(2 * R, 0, 0)),
                         initial_bond_frame(Vec3::Zero(), Vec3(2 * R, 0, 0))};
    return s;
}
/// Increase the deformation parameter s in 0.1 % steps of the predicted failure value; return the
/// load measure at the first step that fails, with the mode.
template <class Apply, class Measure>
std::pair<double, BreakMode> load_to_failure(const BondLimits& lim, TensionCriterion crit, double s_pred, Apply apply,
                                             Measure measure) {
    for (int step = 1; step < 3000; ++step) {
        SingleBond b = single_bond();
        apply(b.k, s_pred * step * 1e-3);
        const BondLoads L = timoshenko_bond_loads(b.k, b.sec, lim, crit);
        if (L.mode != BreakMode::None) return {measure(L), L.mode};
    }
    return {0.0, BreakMode::None};
}
}  // namespace

TEST_CASE("a single bond breaks at the load its criterion predicts, in that mode", "[bond][breakage]") {
    const SingleBond b0 = single_bond();
    const BondSection& s = b0.sec;
    const double big = 1e15;
    // 0.1 % load steps: the first failing step overshoots the threshold by < 0.1 % (issue: 1 %).
    const double tol = 2e-3;
    SECTION("tension") {
        const BondLimits lim{big, 20e6, big};
        auto [N, mode] = load_to_failure(lim, TensionCriterion::OuterFibre, 20e6 * s.A / s.k_axial,
                                         [](BondKinematics& k, double u) { k.xj.x() += u; },
                                         [](const BondLoads& L) { return L.axial; });
        CHECK(mode == BreakMode::Tension);
        CHECK(N == Approx(20e6 * s.A).epsilon(tol));
    }
    SECTION("compression") {
        const BondLimits lim{30e6, big, big};
        auto [N, mode] = load_to_failure(lim, TensionCriterion::OuterFibre, 30e6 * s.A / s.k_axial,
                                         [](BondKinematics& k, double u) { k.xj.x() -= u; },
                                         [](const BondLoads& L) { return -L.axial; });
        CHECK(mode == BreakMode::Compression);
        CHECK(N == Approx(30e6 * s.A).epsilon(tol));
    }
    SECTION("torsion (shear criterion)") {
        const BondLimits lim{big, big, 10e6};
        const double T_pred = 10e6 * s.J / s.rb;
        auto [T, mode] = load_to_failure(lim, TensionCriterion::OuterFibre, T_pred / s.k_torsion,
                                         [](BondKinematics& k, double a) { k.qj = Quat(Eigen::AngleAxisd(a, Vec3::UnitX())); },
                                         [](const BondLoads& L) { return L.torsion; });
        CHECK(mode == BreakMode::Shear);
        CHECK(T == Approx(T_pred).epsilon(tol));
    }
    SECTION("transverse shear") {
        const BondLimits lim{big, big, 10e6};
        const double V_pred = 0.75 * 10e6 * s.A;
        // a transverse displacement w with both ends held against rotation: V = 12EI/(L^3(1+phi)) w
        auto [V, mode] = load_to_failure(lim, TensionCriterion::OuterFibre, V_pred / s.k_shear,
                                         [](BondKinematics& k, double w) { k.xj.y() += w; },
                                         [](const BondLoads& L) { return L.shear; });
        CHECK(mode == BreakMode::Shear);
        CHECK(V == Approx(V_pred).epsilon(tol));
    }
    SECTION("pure bending: outer fibre breaks in tension, reference variant does not") {
        const BondLimits lim{big, 25e6, big};
        const double M_pred = 25e6 * s.I / s.rb;
        // opposite end rotations +a, -a about z: M = (k_near - k_far) a, no shear
        auto bend = [](BondKinematics& k, double a) {
            k.qi = Quat(Eigen::AngleAxisd(a, Vec3::UnitZ()));
            k.qj = Quat(Eigen::AngleAxisd(-a, Vec3::UnitZ()));
        };
        auto moment = [](const BondLoads& L) { return L.bending_i; };
        const double a_pred = M_pred / (s.k_near - s.k_far);
        auto [M, mode] = load_to_failure(lim, TensionCriterion::OuterFibre, a_pred, bend, moment);
        CHECK(mode == BreakMode::Tension);
        CHECK(M == Approx(M_pred).epsilon(tol));
        auto [M2, mode2] = load_to_failure(lim, TensionCriterion::ReferenceMinus, a_pred, bend, moment);
        CHECK(mode2 == BreakMode::None);
        // with a compressive limit, the reference variant breaks in compression at the same moment
        const BondLimits lim_c{25e6, 25e6, big};
        auto [M3, mode3] = load_to_failure(lim_c, TensionCriterion::ReferenceMinus, a_pred, bend, moment);
        CHECK(mode3 == BreakMode::Compression);
        CHECK(M3 == Approx(M_pred).epsilon(tol));
    }
}

TEST_CASE("bond parameters are validated with field, rule and value", "[bond][validation]") {
    BondMaterial m;
    m.youngs_modulus = -1;
    CHECK_THROWS_WITH(validate(m), Catch::Contains("bond.youngs_modulus") && Catch::Contains("> 0") && Catch::Contains("-1"));
    m = BondMaterial{};
    m.poisson = 0.5;
    CHECK_THROWS_WITH(validate(m), Catch::Contains("bond.poisson") && Catch::Contains("(-1, 0.5)"));
    m = BondMaterial{};
    m.radius_multiplier = 0;
    CHECK_THROWS_WITH(validate(m), Catch::Contains("bond.radius_multiplier"));
}

TEST_CASE("a broken bond transmits nothing: after the break the pulled sphere moves freely", "[bond][breakage]") {
    // Two touching spheres, the first clamped, the second pulled away at constant speed by its initial
    // velocity: the bond decelerates it until the tension criterion breaks it. From then on nothing acts
    // on the free sphere (contacts are off, and the spheres separate anyway), so the leapfrog keeps its
    // velocity and spin bitwise and moves it by v dt per step.
    Simulation sim;
    const double R = 1e-3, rho = 1000;
    sim.state.add_sphere(Vec3::Zero(), R, rho);
    sim.state.add_sphere(Vec3(2 * R, 0, 0), R, rho);
    sim.state.dof[0] = kFixAll;
    BondMaterial mat;
    sim.bonds.add(sim.state, 0, 1, mat, BondLimits{1e15, 1e6, 1e15});  // tension 1 MPa, the others unbreakable
    sim.options.contacts = false;
    sim.state.v[1] = Vec3(5.0, 0.3, 0.0);  // mostly axial, a little shear and bending
    sim.initialize();
    std::size_t steps = 0;
    while (sim.bonds.breaks.empty() && steps < 100000) {
        sim.step();
        ++steps;
    }
    REQUIRE(sim.bonds.breaks.size() == 1);
    CHECK(sim.bonds.intact_count() == 0);
    CHECK(sim.state.v[1].x() < 5.0);  // the bond did act before it broke
    sim.step();  // the step after the break: the broken bond's last loads are not applied again
    const Vec3 v = sim.state.v[1], w = sim.state.w[1], x = sim.state.x[1];
    for (int k = 0; k < 200; ++k) sim.step();
    CHECK(sim.state.v[1] == v);
    CHECK(sim.state.w[1] == w);
    CHECK((sim.state.x[1] - (x + 200 * sim.dt() * v)).norm() < 1e-12 * x.norm());  // 200 additions of v dt
    CHECK(sim.state.x[0] == Vec3::Zero());
}
