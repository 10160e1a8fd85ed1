// Determinism of the full engine: a bonded tube with stochastic bond strengths is crushed between
// two plates until bonds break and contacts form. The run must be bitwise identical whatever the
// number of OpenMP threads (every parallel loop writes per-item results that are gathered or summed
// in a fixed order), and the stochastic strengths are a pure function of the seed.
#include "core/bond_strength.h"
#include "core/simulation.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

using namespace stalk;

namespace {

struct TubeSpec {
    int rings = 6;
    int per_ring = 12;
    double radius = 1e-3;     // [m]
    double density = 1000;    // [kg/m³]
    std::uint64_t seed = 42;
    double cov = 0.5;
    double plate_speed = 0.5;  // [m/s] each plate
    double softening = 0;      // BondMaterial::softening (0: brittle)
    bool particle_contacts = true;
};

/// 6 rings of 12 touching spheres (ring axis z), ring and axial bonds with strengths drawn by
/// draw_bond_strengths; two plates (normals +y and -y) touching the tube move towards each other.
Simulation make_crushed_tube(const TubeSpec& t) {
    Simulation sim;
    const double R = t.radius;
    const double rc = R / std::sin(M_PI / t.per_ring);  // neighbours in a ring touch
    for (int r = 0; r < t.rings; ++r)
        for (int k = 0; k < t.per_ring; ++k) {
            const double a = 2 * M_PI * k / t.per_ring;
            sim.state.add_sphere(Vec3(rc * std::cos(a), rc * std::sin(a), 2 * R * r), R, t.density, r);
        }
    std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs;
    for (int r = 0; r < t.rings; ++r)
        for (int k = 0; k < t.per_ring; ++k) {
            const std::uint32_t p = r * t.per_ring + k;
            pairs.emplace_back(p, r * t.per_ring + (k + 1) % t.per_ring);
            if (r + 1 < t.rings) pairs.emplace_back(p, p + t.per_ring);
        }
    StrengthSpec spec;
    spec.mean_compressive = 30e6;
    spec.mean_tensile = 15e6;
    spec.mean_shear = 10e6;
    spec.cov_compressive = spec.cov_tensile = spec.cov_shear = t.cov;
    const std::vector<BondStrength> s = draw_bond_strengths(spec, t.seed, pairs.size());
    BondMaterial bm;  // E = 1 GPa
    bm.softening = t.softening;
    for (std::size_t b = 0; b < pairs.size(); ++b)
        sim.bonds.add(sim.state, pairs[b].first, pairs[b].second, bm,
                      BondLimits{s[b].compressive, s[b].tensile, s[b].shear});

    ContactMaterial cm;
    cm.youngs_modulus = 1e9;  // stiff enough that the plates crush the rings rather than sink into spheres
    cm.restitution = 0.5;
    cm.friction = 0.3;
    cm.rolling_friction = 0.01;
    sim.options.particle_material = cm;
    sim.options.contacts = t.particle_contacts;
    const double y0 = rc + R;  // plates touch the outermost spheres
    Tool lower = make_plane("lower", Vec3(0, -y0, 0), Vec3::UnitY(), cm);
    Tool upper = make_plane("upper", Vec3(0, y0, 0), -Vec3::UnitY(), cm);
    lower.programme = {MotionSegment{1.0, Vec3(0, t.plate_speed, 0)}};
    upper.programme = {MotionSegment{1.0, Vec3(0, -t.plate_speed, 0)}};
    sim.tools = {lower, upper};
    return sim;
}

constexpr double kCrushTime = 2e-3;  // [s] plates close by 2 * 0.5 m/s * 2 ms = 2 mm of a 9.7 mm outer diameter;
                                     // all bonds that break here break before 1.5 ms

struct Trace {
    AlignedVector<Vec3> x, v, w;
    std::vector<Vec3> tool_forces;  // both plates, sampled during the run
    std::vector<double> energies;   // the energy account's running terms and the contact sums, sampled
    std::vector<double> q;          // orientations at the end (quaternion coefficients)
    std::vector<double> final_energy;  // the stored terms at the end (update_energy: bond strain, contact, gravity)
    std::vector<BreakEvent> breaks;
    std::size_t active_contacts_max = 0;
    std::size_t initially_broken = 0;
};

/// Threads a parallel region really gets (omp_set_num_threads is a request).
int team_size() {
    int n = 0;
#pragma omp parallel
    {
#pragma omp single
        n = omp_get_num_threads();
    }
    return n;
}

/// How the steps are driven: Simulation::run_until (one parallel region for the run, the threads'
/// parts balanced to their speeds), step() in a loop (a region per step), or run_until with the parts
/// pinned to a lopsided split (thread 0 takes a fifth of every list).
/// Rebalanced: the lopsided split as the start, balancing on (the balancer publishes new cuts during the run).
enum class Driver { Run, StepLoop, Lopsided, Rebalanced };

Trace crush(const TubeSpec& spec, int threads, Driver driver = Driver::Run) {
    const int saved = omp_get_max_threads();
    omp_set_dynamic(0);
    omp_set_num_threads(threads);
    REQUIRE(team_size() == threads);
    Simulation sim = make_crushed_tube(spec);
    if (driver == Driver::Lopsided || driver == Driver::Rebalanced) {
        sim.options.balance_threads = driver == Driver::Rebalanced;
        sim.set_team_bounds({0.0, 0.2, 1.0});
    }
    sim.initialize();
    Trace tr;
    tr.initially_broken = sim.initially_broken();
    const auto observe = [&tr](const Simulation& s) {
            for (const Tool& t : s.tools) tr.tool_forces.push_back(t.force);
            const EnergyAccount& e = s.energy();  // reductions over particles, pairs and tool contacts
            const ContactStats& c = s.contact_stats();
            for (double x : {e.kinetic, e.work_tools, e.work_external, e.work_constraints, e.local_damping,
                             e.viscous_damping, e.bond_damping, e.contact_damping, e.friction, e.rolling_friction,
                             e.broken_bonds, c.elastic_energy, c.damping_power, c.friction_power,
                             static_cast<double>(c.active), static_cast<double>(c.tool_active)})
                tr.energies.push_back(x);
            tr.active_contacts_max = std::max(tr.active_contacts_max, s.contact_stats().active);
    };
    if (driver == Driver::StepLoop) {  // what run_until does, one step() at a time
        while (sim.time() + 0.5 * sim.dt() < kCrushTime) {
            sim.step();
            if (sim.steps() % 50 == 0) observe(sim);
        }
        observe(sim);
    } else {
        sim.run_until(kCrushTime, observe, 50);
    }
    if (driver == Driver::Lopsided) REQUIRE(sim.team_bounds() == std::vector<double>{0.0, 0.2, 1.0});
    // thread 0 with a fifth of the work finishes first every step: the balancer moves its cut up and
    // publishes it (at least once by 3/4 of a chunk)
    if (driver == Driver::Rebalanced) REQUIRE(sim.team_bounds()[1] > 0.2);
    tr.x = sim.state.x;
    tr.v = sim.state.v;
    tr.w = sim.state.w;
    for (const Quat& q : sim.state.q)
        for (int c = 0; c < 4; ++c) tr.q.push_back(q.coeffs()[c]);
    const EnergyAccount& e = sim.update_energy();
    tr.final_energy = {e.kinetic, e.bond_strain, e.contact_elastic, e.gravity_potential, e.initial};
    tr.breaks = sim.bonds.breaks;
    omp_set_num_threads(saved);
    return tr;
}

bool same_breaks(const std::vector<BreakEvent>& a, const std::vector<BreakEvent>& b) {
    if (a.size() != b.size()) return false;
    for (std::size_t k = 0; k < a.size(); ++k) {
        // std::isnan-free comparison: stress_ratio is INFINITY for initial breaks (INFINITY == INFINITY)
        if (a[k].time != b[k].time || a[k].bond != b[k].bond || a[k].i != b[k].i || a[k].j != b[k].j ||
            a[k].position != b[k].position || a[k].mode != b[k].mode || a[k].stress_ratio != b[k].stress_ratio)
            return false;
    }
    return true;
}

template <class Vecs>
std::size_t count_mismatches(const Vecs& a, const Vecs& b) {
    if (a.size() != b.size()) return a.size() + b.size();
    std::size_t n = 0;
    for (std::size_t k = 0; k < a.size(); ++k) n += (a[k] != b[k]);  // bitwise: exact ==, no tolerance
    return n;
}

}  // namespace

namespace {
/// Every recorded quantity of b equals a's bitwise.
void check_same(const Trace& one, const Trace& two) {
    // Exact equality: any reordering of a floating-point sum would show up in the last bits.
    CHECK(count_mismatches(one.x, two.x) == 0);
    CHECK(count_mismatches(one.v, two.v) == 0);
    CHECK(count_mismatches(one.w, two.w) == 0);
    CHECK(count_mismatches(one.q, two.q) == 0);
    CHECK(count_mismatches(one.final_energy, two.final_energy) == 0);
    CHECK(count_mismatches(one.tool_forces, two.tool_forces) == 0);
    CHECK(one.tool_forces.size() == two.tool_forces.size());
    CHECK(same_breaks(one.breaks, two.breaks));
    // the parallel reductions (kinetic energy, powers, contact sums, tool forces) are bitwise equal too
    REQUIRE(one.energies.size() == two.energies.size());
    std::size_t energy_mismatches = 0;
    for (std::size_t k = 0; k < one.energies.size(); ++k) energy_mismatches += one.energies[k] != two.energies[k];
    CHECK(energy_mismatches == 0);
}
}  // namespace

TEST_CASE("crushing a bonded tube is bitwise identical with 1 and 2 OpenMP threads", "[determinism][openmp]") {
    const TubeSpec spec;
    const Trace one = crush(spec, 1);
    // The scenario must exercise breaking and contacts, otherwise the comparison proves little.
    const std::size_t dynamic_breaks = one.breaks.size() - one.initially_broken;
    INFO("bonds broken during the run: " << dynamic_breaks << ", max active contacts: " << one.active_contacts_max);
    REQUIRE(dynamic_breaks >= 5);
    REQUIRE(one.active_contacts_max >= 1);
    double tool_contacts_max = 0, rolling_dissipation = 0;  // the plate contacts and rolling terms are exercised
    for (std::size_t k = 0; k + 16 <= one.energies.size(); k += 16) {
        tool_contacts_max = std::max(tool_contacts_max, one.energies[k + 15]);
        rolling_dissipation = one.energies[k + 9];
    }
    CHECK(tool_contacts_max > 0);
    CHECK(rolling_dissipation > 0);
    SECTION("2 threads, one region for the run, parts balanced to the threads' speeds") {
        check_same(one, crush(spec, 2, Driver::Run));
    }
    SECTION("2 threads, one region per step") { check_same(one, crush(spec, 2, Driver::StepLoop)); }
    SECTION("2 threads, thread 0 pinned to a fifth of every list") { check_same(one, crush(spec, 2, Driver::Lopsided)); }
    SECTION("2 threads, started at a fifth, the cuts rebalanced and republished during the run") {
        check_same(one, crush(spec, 2, Driver::Rebalanced));
    }
}

TEST_CASE("softening bonds and tool-only contacts give the same run on 1 and 2 threads", "[determinism][openmp]") {
    // Two paths the brittle crush does not take: the serial softening pass between the bond barriers,
    // and a run without particle-particle contacts (no pair phase, no pair barrier).
    SECTION("softening bonds (damage pass by thread 0, an extra barrier)") {
        TubeSpec spec;
        spec.softening = 0.5;
        const Trace one = crush(spec, 1);
        REQUIRE(one.breaks.size() - one.initially_broken >= 1);  // damage ran to failure somewhere
        double softening_loss = 0;
        for (std::size_t k = 10; k < one.energies.size(); k += 16) softening_loss = one.energies[k];
        CHECK(softening_loss > 0);  // broken_bonds energy: damage dissipated
        check_same(one, crush(spec, 2));
        check_same(one, crush(spec, 2, Driver::StepLoop));
    }
    SECTION("particle-particle contacts off: only the plates touch the particles") {
        TubeSpec spec;
        spec.particle_contacts = false;
        const Trace one = crush(spec, 1);
        CHECK(one.active_contacts_max == 0);
        check_same(one, crush(spec, 2));
        check_same(one, crush(spec, 2, Driver::Lopsided));
    }
}

TEST_CASE("the same seed reproduces the run, another seed changes the break list", "[determinism][seed]") {
    TubeSpec spec;
    const Trace a = crush(spec, 2);
    const Trace b = crush(spec, 2);
    CHECK(count_mismatches(a.x, b.x) == 0);
    CHECK(count_mismatches(a.v, b.v) == 0);
    CHECK(count_mismatches(a.tool_forces, b.tool_forces) == 0);
    CHECK(same_breaks(a.breaks, b.breaks));
    spec.seed = 43;
    const Trace c = crush(spec, 2);
    REQUIRE(c.breaks.size() > c.initially_broken);  // the other seed breaks bonds too
    CHECK_FALSE(same_breaks(a.breaks, c.breaks));
    CHECK(count_mismatches(a.x, c.x) > 0);
}
