// Effects of the testing machine in the press tests (core/lab.h): machine compliance (a spring in series
// with the tool), seating offset (a zero-force toe), gravity on the specimen, and the tool friction
// acting at every tool. Small specimens (15 rings) keep each run to a fraction of a second.
#include "core/lab.h"
#include "core/lab_detail.h"

#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

using namespace stalk;

namespace {

SpecimenSpec small_specimen() {
    SpecimenSpec spec;
    spec.length = 0.040;  // 15 rings of 18 spheres
    spec.mass *= spec.length / 0.1239;
    return spec;
}

MaterialSpec unbreakable_frictionless() {
    MaterialSpec mat;
    mat.strength.mean_compressive = mat.strength.mean_tensile = mat.strength.mean_shear = 1e15;
    mat.particle.friction = mat.particle.rolling_friction = 0;
    mat.tool.friction = mat.tool.rolling_friction = 0;
    return mat;
}

/// Crosshead travel at which the loading branch first reaches force F (linear interpolation).
double x_at_force(const TestRun& r, double F) {
    for (std::size_t k = 1; k < r.curve.size(); ++k) {
        const CurveSample &a = r.curve[k - 1], &b = r.curve[k];
        if (b.branch != 0) break;
        if (a.force < F && b.force >= F) return a.x + (F - a.force) / (b.force - a.force) * (b.x - a.x);
    }
    return NAN;
}

/// Force of the loading branch at x (linear interpolation), NAN outside.
double force_at(const TestRun& r, double x) {
    for (std::size_t k = 1; k < r.curve.size(); ++k) {
        const CurveSample &a = r.curve[k - 1], &b = r.curve[k];
        if (b.branch != 0) break;
        if (a.x <= x && b.x >= x) return b.x > a.x ? a.force + (x - a.x) / (b.x - a.x) * (b.force - a.force) : a.force;
    }
    return NAN;
}

/// Sphere diameter of the ring18 layout (specimen.h): d = D sin(pi/18) / (1 + sin(pi/18)).
double sphere_diameter(const SpecimenSpec& s) {
    const double sn = std::sin(M_PI / 18);
    return s.diameter * sn / (1 + sn);
}

/// Supports under the rings at x = +-5 d and the anvil on the middle ring (15 rings: one at x = 0): every
/// tool touches the specimen at the start, so the loading starts without a rigid-body flight and impact.
BendingProtocol quasi_static_bending() {
    BendingProtocol p;
    p.span = 10 * sphere_diameter(small_specimen());
    p.speed = 0.02;
    p.unload = false;
    return p;
}

}  // namespace

TEST_CASE("machine compliance: the recorded slope is that of springs in series, 1/(1/k0 + c)", "[lab][effects]") {
    const SpecimenSpec spec = small_specimen();
    const MaterialSpec mat = unbreakable_frictionless();
    RunOptions opt;
    opt.simulation.local_damping = 0.7;  // quasi-static: no ringing of the specimen
    // The secant slope between two force levels, (F2 - F1) / (x(F2) - x(F1)): quasi-statically the tool
    // travels the same between them whatever the machine, and the crosshead c (F2 - F1) more, so
    // 1/k = 1/k0 + c holds exactly for the secant even on the nonlinear (Hertz) start of the curve.
    // The window starts at 10 N: after the first contact the tool (a body of the specimen's mass) has to
    // slow down from the crosshead speed to the series-spring speed, a transient that is over by then
    // (measured with c = 1e-5: window 2-6 N -7 %, 5-15 N -1.4 %, 10-20 N -0.6 %).
    const double F1 = 10.0, F2 = 20.0;
    BendingProtocol p = quasi_static_bending();
    p.end_displacement = 0.25e-3;
    p.sample_every = p.end_displacement / 200;
    const TestRun rigid = run_bending(spec, mat, p, 1, opt);
    REQUIRE(rigid.peak_force > F2);
    const double k0 = (F2 - F1) / (x_at_force(rigid, F2) - x_at_force(rigid, F1));
    INFO("k0 = " << k0 << " N/m");
    // (c = 1e-8 changes the slope by c k0 = 0.2 %, inside the tolerance: that case checks that a tiny
    // spring leaves the curve as it is, not that it is applied; 1e-5 and 1e-4 change it 2.7x and 19x)
    for (double c : {1e-8, 1e-5, 1e-4}) {
        BendingProtocol q = p;
        q.machine_compliance = c;
        q.end_displacement = p.end_displacement + 1.3 * c * F2;  // the crosshead has to travel further
        q.sample_every = q.end_displacement / 200;
        // the series system is softer: at c = 1e-4 it is quasi-static at 5x the speed (fewer steps)
        if (c * k0 > 10) q.speed = 5 * p.speed;
        const TestRun soft = run_bending(spec, mat, q, 1, opt);
        REQUIRE(soft.peak_force > F2);
        const double k = (F2 - F1) / (x_at_force(soft, F2) - x_at_force(soft, F1));
        const double expect = 1.0 / (1.0 / k0 + c);
        INFO("c = " << c << " m/N: slope " << k << " N/m, springs in series " << expect << " N/m, max kinetic ratio "
                    << soft.max_kinetic_ratio << ", " << soft.steps << " steps, " << soft.wall_seconds << " s");
        CHECK(k == Approx(expect).epsilon(0.02));
        // quasi-static: the recorded travel is the anvil travel plus the spring's extension c F
        CHECK(soft.curve.back().x == Approx(q.end_displacement).margin(q.sample_every));
    }
}

TEST_CASE("machine compliance in compression: the recorded secant slope is that of springs in series", "[lab][effects]") {
    // As for bending: quasi-statically (local damping, unbreakable frictionless bonds, plates touching
    // from the start) the secant slope between two force levels of the crosshead curve is 1/(1/k0 + c)
    // exactly. x is the crosshead travel as a fraction of D.
    const SpecimenSpec spec = small_specimen();
    const MaterialSpec mat = unbreakable_frictionless();
    RunOptions opt;
    opt.simulation.local_damping = 0.7;
    CompressionProtocol p;
    p.speed = 0.005;
    p.unload = false;
    p.end_deflection = 60e-6 / spec.diameter;
    p.sample_every = p.end_deflection / 200;
    const TestRun rigid = run_compression(spec, mat, p, 1, opt);
    const double F2 = 0.8 * rigid.peak_force, F1 = 0.4 * rigid.peak_force;  // away from the start transient
    const double k0 = (F2 - F1) / ((x_at_force(rigid, F2) - x_at_force(rigid, F1)) * spec.diameter);
    INFO("k0 = " << k0 << " N/m, window " << F1 << " - " << F2 << " N");
    for (double c : {1e-6, 1e-5}) {  // c k0 about 0.45 and 4.5
        CompressionProtocol q = p;
        q.machine_compliance = c;
        q.end_deflection = p.end_deflection + 1.3 * c * rigid.peak_force / spec.diameter;
        q.sample_every = q.end_deflection / 200;
        const TestRun soft = run_compression(spec, mat, q, 1, opt);
        REQUIRE(soft.peak_force > F2);
        const double k = (F2 - F1) / ((x_at_force(soft, F2) - x_at_force(soft, F1)) * spec.diameter);
        const double expect = 1.0 / (1.0 / k0 + c);
        INFO("c = " << c << " m/N: slope " << k << " N/m, springs in series " << expect << " N/m, max kinetic ratio "
                    << soft.max_kinetic_ratio);
        CHECK(k == Approx(expect).epsilon(0.02));  // as bending's: the tool-body transient is over in the window
    }
}

TEST_CASE("machine compliance: compression is stable from 1e-8 to 1e-4 m/N", "[lab][effects]") {
    const SpecimenSpec spec = small_specimen();
    MaterialSpec mat;  // with friction and breakable bonds
    CompressionProtocol p;
    p.end_deflection = 0.3;
    p.speed = 1.0;
    p.sample_every = 0.01;
    const TestRun rigid = run_compression(spec, mat, p, 1);
    for (double c : {1e-8, 1e-4}) {
        CompressionProtocol q = p;
        q.machine_compliance = c;
        const TestRun r = run_compression(spec, mat, q, 1);
        INFO("c = " << c << ": peak " << r.peak_force << " N (rigid " << rigid.peak_force << " N); " << r.steps
                    << " steps in " << r.wall_seconds << " s");
        CHECK(std::isfinite(r.peak_force));
        CHECK(r.peak_force > 0);
        // the run went through: loading to the end deflection and the unloading branch recorded
        CHECK(r.curve.back().branch == 1);
        if (c == 1e-8) CHECK(r.peak_force == Approx(rigid.peak_force).epsilon(0.05));
        else CHECK(r.peak_force < rigid.peak_force);  // the compliant machine reaches less deformation
    }
}

TEST_CASE("seating offset: a zero-force toe, then the curve without offset shifted by the offset", "[lab][effects]") {
    const SpecimenSpec spec = small_specimen();
    const MaterialSpec mat = unbreakable_frictionless();
    BendingProtocol p;
    p.span = 0.030;
    p.end_displacement = 0.5e-3;
    p.sample_every = 1e-5;
    const TestRun base = run_bending(spec, mat, p, 1);
    BendingProtocol q = p;
    const int shift = 20;
    q.seating_offset = shift * p.sample_every;  // 0.2 mm
    const TestRun off = run_bending(spec, mat, q, 1);
    double fmax = 0;
    for (const CurveSample& c : base.curve) fmax = std::max(fmax, std::abs(c.force));
    // toe: no force until the anvil has closed the offset
    for (const CurveSample& c : off.curve)
        if (c.x < q.seating_offset - 1e-9) CHECK(c.force == 0.0);
    // the loading branch, shifted: same force at the same travel past contact
    double worst = 0;
    std::size_t compared = 0;
    for (const CurveSample& c : base.curve) {
        if (c.branch != 0) continue;
        const double f = force_at(off, c.x + q.seating_offset);
        if (!std::isfinite(f)) continue;
        worst = std::max(worst, std::abs(f - c.force));
        ++compared;
    }
    INFO("compared " << compared << " samples; worst difference " << worst << " N of peak " << fmax << " N");
    CHECK(compared >= base.curve.size() / 2 - 2);
    // the two runs see the contact at different phases of the time step (the anvil travels speed*dt per step)
    CHECK(worst < 0.01 * fmax);
    CHECK(off.peak_x == Approx(base.peak_x + q.seating_offset).margin(2 * p.sample_every));
    CHECK(off.peak_force == Approx(base.peak_force).epsilon(0.01));
    // compression: the toe is offset / D long
    CompressionProtocol cp;
    cp.end_deflection = 0.1;
    cp.unload = false;
    cp.seating_offset = 0.5e-3;
    const TestRun comp = run_compression(spec, mat, cp, 1);
    for (const CurveSample& c : comp.curve)
        if (c.x < cp.seating_offset / spec.diameter - 1e-9) CHECK(c.force == 0.0);
    CHECK(comp.curve.back().x == Approx(0.1 + cp.seating_offset / spec.diameter).margin(cp.sample_every));
    CHECK(comp.peak_force > 0);
}

TEST_CASE("gravity: the specimen on the bending supports settles to a support reaction equal to its weight", "[lab][effects]") {
    const SpecimenSpec spec = small_specimen();
    const MaterialSpec mat;
    BendingProtocol p;
    p.span = 0.030;
    p.gravity = 9.81;
    RunOptions opt;
    opt.simulation.local_damping = 0.7;  // settle within a few ms
    SpecimenInfo info;
    Simulation sim = detail::make_specimen_simulation(spec, mat, 1, opt, info);
    detail::add_bending_tools(sim, spec, mat, p);
    sim.initialize();
    double total_mass = 0;
    for (double m : sim.state.mass) total_mass += m;
    REQUIRE(total_mass == Approx(spec.mass).epsilon(1e-12));
    double sum = 0;
    int n = 0;
    sim.run_until(0.01, [&](const Simulation& s) {
        if (s.time() < 0.008) return;
        sum += s.tools[0].force.z() + s.tools[1].force.z();  // the specimen pushes the supports down
        ++n;
    }, 10);
    const double reaction = -sum / n;
    INFO("mean support reaction " << reaction << " N, weight " << spec.mass * 9.81 << " N; anvil force "
                                  << sim.tools[2].force.z() << " N");
    CHECK(reaction == Approx(spec.mass * 9.81).epsilon(0.01));
    CHECK(sim.tools[2].force.z() == 0.0);  // the specimen settled away from the anvil
    // without the option, no gravity (today's press test)
    BendingProtocol p0 = p;
    p0.gravity = 0;
    Simulation sim0 = detail::make_specimen_simulation(spec, mat, 1, opt, info);
    detail::add_bending_tools(sim0, spec, mat, p0);
    CHECK(sim0.options.gravity.norm() == 0.0);
    // gravity adds the weight and nothing else: the supports sit where they do without it, touching the
    // specimen (before session 6 they were 0.1 mm lower without gravity for this specimen and span)
    for (int t = 0; t < 3; ++t) CHECK(sim0.tools[t].origin.z() == sim.tools[t].origin.z());
    for (int t = 0; t < 2; ++t) {
        double gap = INFINITY;  // clearance between the support and the nearest sphere
        for (std::size_t k = 0; k < sim0.state.size(); ++k)
            gap = std::min(gap, (sim0.state.x[k] - sim0.tools[t].origin).cwiseProduct(Vec3(1, 0, 1)).norm() -
                                    sim0.state.radius[k] - p.support_radius);
        CHECK(std::abs(gap) < 1e-12);
    }
}

TEST_CASE("tool friction dissipates in every test (bending supports and anvil, plates, knife)", "[lab][effects]") {
    // (all tools go through ContactSet::apply_tools with make_contact_pair(particle, tool.material))
    // every tool's contact pair takes its friction from MaterialSpec::tool (mean with the particles'):
    // with particle friction 0 and tool friction mu, the dissipated friction energy is zero only for mu = 0
    const SpecimenSpec spec = small_specimen();
    MaterialSpec mat;
    mat.particle.friction = 0;
    BendingProtocol p;
    p.span = 0.030;
    p.end_displacement = 1e-3;
    CompressionProtocol cp;
    cp.end_deflection = 0.2;
    CuttingProtocol kp;
    kp.support_span = 0.030;  // the small specimen is 40 mm long
    kp.max_time = 0.01;
    for (double mu : {0.0, 0.5}) {
        mat.tool.friction = mu;
        const TestRun b = run_bending(spec, mat, p, 1);
        const TestRun c = run_compression(spec, mat, cp, 1);
        const TestRun k = run_cutting(spec, mat, kp, 1);
        INFO("tool friction " << mu << ": friction energy bending " << b.energy.friction << " J, compression "
                              << c.energy.friction << " J, cutting " << k.energy.friction << " J");
        if (mu == 0) {
            CHECK(b.energy.friction == 0.0);
            CHECK(c.energy.friction == 0.0);
            CHECK(k.energy.friction == 0.0);
        } else {
            CHECK(b.energy.friction > 0);
            CHECK(c.energy.friction > 0);
            CHECK(k.energy.friction > 0);
        }
    }
}

TEST_CASE("effect options: validation names the field, the rule and the value", "[lab][effects]") {
    auto check = [](auto fn, const char* field, const char* value) {
        CHECK_THROWS_WITH(fn(), Catch::Contains(field) && Catch::Contains(">= 0") && Catch::Contains(value));
    };
    const double D = 18.2e-3;
    BendingProtocol b;
    b.machine_compliance = -1e-6;
    check([&] { validate(b, D); }, "tests.bending.machine_compliance", "-1e-06");
    b = BendingProtocol{};
    b.seating_offset = -0.001;
    check([&] { validate(b, D); }, "tests.bending.seating_offset", "-0.001");
    b = BendingProtocol{};
    b.gravity = -9.81;
    check([&] { validate(b, D); }, "tests.bending.gravity", "-9.81");
    CompressionProtocol c;
    c.machine_compliance = -2;
    check([&] { validate(c); }, "tests.compression.machine_compliance", "-2");
    c = CompressionProtocol{};
    c.seating_offset = -3;
    check([&] { validate(c); }, "tests.compression.seating_offset", "-3");
    c = CompressionProtocol{};
    c.gravity = -4;
    check([&] { validate(c); }, "tests.compression.gravity", "-4");
    MaterialSpec m;
    m.bond.softening = -0.5;
    check([&] { validate(m); }, "material.bond.softening", "-0.5");
    // the defaults are today's model
    CHECK(BendingProtocol{}.machine_compliance == 0);
    CHECK(BendingProtocol{}.seating_offset == 0);
    CHECK(BendingProtocol{}.gravity == 0);
    CHECK(CompressionProtocol{}.machine_compliance == 0);
    CHECK(CompressionProtocol{}.seating_offset == 0);
    CHECK(CompressionProtocol{}.gravity == 0);
    CHECK(BondMaterial{}.softening == 0);
    CHECK(SpecimenSpec{}.pith_modulus_ratio == 0);
}
