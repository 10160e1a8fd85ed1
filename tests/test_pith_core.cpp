// The pith core of the specimen (SpecimenSpec::pith_modulus_ratio): layout, mass, bond properties, and
// the initial bending and compression stiffness of the bonded network (linear static solution) as the
// ratio grows from 0 (hollow tube).
#include "core/lab.h"
#include "core/linear_static.h"
#include "core/specimen.h"
#include "specimen_fixtures.h"

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

using namespace stalk;

namespace {

SpecimenSpec small_specimen(double ratio) {
    SpecimenSpec spec = testing::short_specimen(0.040);
    spec.pith_modulus_ratio = ratio;
    return spec;
}

testing::Stiffness network_stiffness(double ratio) { return testing::network_stiffness(small_specimen(ratio)); }
using testing::Stiffness;

}  // namespace

TEST_CASE("pith core: layout, mass and bond properties", "[specimen][pith]") {
    SpecimenInfo hollow_info, info;
    const double ratio = 1.0 / 17;
    Simulation hollow, sim;
    MaterialSpec m0;
    hollow_info = build_specimen(small_specimen(0), m0.bond, m0.strength, 1, hollow);
    info = build_specimen(small_specimen(ratio), m0.bond, m0.strength, 1, sim);
    const std::size_t rind = hollow_info.particles, sections = info.sections;
    // hollow: no pith at all
    CHECK(hollow_info.pith_particles == 0);
    CHECK(hollow_info.pith_bonds == 0);
    CHECK(hollow.state.size() == rind);
    // one pith sphere per section on the axis, 18 spokes per section and an axial pith chain
    CHECK(info.pith_particles == sections);
    CHECK(sim.state.size() == rind + sections);
    CHECK(info.pith_bonds == 18 * sections + sections - 1);
    CHECK(sim.bonds.size() == hollow.bonds.size() + info.pith_bonds);
    for (std::size_t k = 0; k < sections; ++k) {
        const std::size_t p = rind + k;
        CHECK(sim.state.x[p].y() == 0.0);
        CHECK(sim.state.x[p].z() == 0.0);
        CHECK(sim.state.group[p] == static_cast<int>(k));
    }
    // mass: conserved, the pith carries the pith cylinder at 0.1 of the rind's apparent density
    double total = 0, pith = 0;
    for (std::size_t p = 0; p < sim.state.size(); ++p) (p < rind ? total : pith) += sim.state.mass[p];
    total += pith;
    CHECK(total == Approx(small_specimen(ratio).mass).epsilon(1e-12));
    CHECK(pith == Approx(info.pith_mass).epsilon(1e-12));
    const double D = 18.2e-3, r_in = info.ring_radius - info.sphere_radius;
    const double Ap = M_PI * r_in * r_in, Ar = M_PI * (0.25 * D * D - r_in * r_in);
    CHECK(pith / total == Approx(kPithDensityRatio * Ap / (kPithDensityRatio * Ap + Ar)).epsilon(1e-12));
    // the rind is unchanged: same bonds, same strengths, same stiffness
    for (std::size_t b = 0; b < hollow.bonds.size(); ++b) {
        CHECK(sim.bonds.limits[b].tensile == hollow.bonds.limits[b].tensile);
        CHECK(sim.bonds.section[b].k_axial == hollow.bonds.section[b].k_axial);
    }
    // pith bonds: modulus and strengths scaled by the ratio (CoV 0 by default: exact)
    const std::size_t spoke = hollow.bonds.size();  // first pith bond: a spoke of section 0
    const BondSection& s = sim.bonds.section[spoke];
    CHECK(s.L0 == Approx(info.ring_radius).epsilon(1e-12));
    MaterialSpec mat;
    CHECK(s.k_axial == Approx(ratio * mat.bond.youngs_modulus * s.A / s.L0).epsilon(1e-12));
    CHECK(sim.bonds.limits[spoke].tensile == Approx(ratio * mat.strength.mean_tensile).epsilon(1e-12));
    // the pith barely shortens the time step (measured: -5 % at 1/17, the 19 bonds on the pith sphere)
    CHECK(sim.estimate_time_step().bonds >= 0.9 * hollow.estimate_time_step().bonds);
    // validation
    SpecimenSpec bad = small_specimen(-0.1);
    CHECK_THROWS_WITH(validate(bad), Catch::Contains("specimen.pith_modulus_ratio") && Catch::Contains(">= 0") &&
                                         Catch::Contains("-0.1"));
}

TEST_CASE("pith core: bending and compression stiffness rise monotonically with the ratio from the hollow tube",
          "[specimen][pith]") {
    const Stiffness hollow = network_stiffness(0);
    const Stiffness tiny = network_stiffness(1e-6);
    INFO("hollow: bending " << hollow.bending << " N/m, compression " << hollow.compression << " N/m");
    CHECK(tiny.bending == Approx(hollow.bending).epsilon(1e-4));
    CHECK(tiny.compression == Approx(hollow.compression).epsilon(1e-4));
    Stiffness prev = tiny;
    for (double ratio : {0.01, 1.0 / 17, 0.2, 1.0}) {
        const Stiffness k = network_stiffness(ratio);
        INFO("ratio " << ratio << ": bending " << k.bending << " N/m (x" << k.bending / hollow.bending << "), compression "
                      << k.compression << " N/m (x" << k.compression / hollow.compression << ")");
        CHECK(k.bending > prev.bending);
        CHECK(k.compression > prev.compression);
        prev = k;
    }
    // the pith acts most on the cross-section: compression gains more than bending
    const Stiffness lit = network_stiffness(1.0 / 17);
    CHECK(lit.compression / hollow.compression > lit.bending / hollow.bending);
}

TEST_CASE("pith core: the laboratory tests run with a pith", "[specimen][pith]") {
    const SpecimenSpec spec = small_specimen(1.0 / 17);
    MaterialSpec mat;
    CompressionProtocol p;
    p.end_deflection = 0.3;
    const TestRun with = run_compression(spec, mat, p, 1);
    const TestRun without = run_compression(small_specimen(0), mat, p, 1);
    INFO("compression peak with pith " << with.peak_force << " N, hollow " << without.peak_force << " N");
    CHECK(with.specimen.pith_particles == with.specimen.sections);
    CHECK(with.peak_force > without.peak_force);
}
