// Transverse anisotropy of the rind (SpecimenSpec::transverse_modulus_ratio, transverse_strength_ratio):
// the bonds within a cross-section (across the fibres) against the axial ones (along them).
//
// References: (1) the bond properties themselves (modulus and drawn strengths scaled, nothing else);
// (2) the linear static solution of the network under sideward compression by two lines along the
// whole specimen: every section is loaded alike, so the solution deforms every section alike and the
// axial bonds, whose two ends then translate and rotate (about the axis) alike, are not deformed; all
// the stiffness is the in-section bonds', whose E and G both scale with the ratio, so the compression
// stiffness is exactly ratio x the isotropic one; (3) a quasi-static compression run: the strengths do
// not enter the force law before a bond breaks, so the curve is bitwise the isotropic one up to the
// first break, and with equal strengths (CoV 0) that break is a ring bond at a plate travel scaled by
// the strength ratio (linear network: bond stress proportional to the sections' deformation).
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

SpecimenSpec small_specimen(double modulus_ratio, double strength_ratio) {
    SpecimenSpec spec = testing::short_specimen(0.040);
    spec.transverse_modulus_ratio = modulus_ratio;
    spec.transverse_strength_ratio = strength_ratio;
    return spec;
}

bool in_section(const Simulation& sim, std::size_t b) {
    return sim.state.group[sim.bonds.pi[b]] == sim.state.group[sim.bonds.pj[b]];
}

testing::Stiffness network_stiffness(double modulus_ratio) {
    return testing::network_stiffness(small_specimen(modulus_ratio, 1.0));
}
using testing::Stiffness;

}  // namespace

TEST_CASE("transverse anisotropy: the in-section bonds' modulus and strengths are scaled, nothing else",
          "[specimen][transverse]") {
    MaterialSpec mat;
    mat.strength.cov_compressive = mat.strength.cov_tensile = mat.strength.cov_shear = 0.2;
    Simulation iso, one, aniso;
    const SpecimenInfo info = build_specimen(small_specimen(1.0, 1.0), mat.bond, mat.strength, 7, iso);
    (void)build_specimen(small_specimen(1.0, 1.0), mat.bond, mat.strength, 7, one);
    const double re = 0.2, rs = 0.5;
    (void)build_specimen(small_specimen(re, rs), mat.bond, mat.strength, 7, aniso);
    REQUIRE(aniso.bonds.size() == iso.bonds.size());
    REQUIRE(aniso.state.size() == iso.state.size());
    std::size_t ring = 0, axial = 0;
    for (std::size_t b = 0; b < iso.bonds.size(); ++b) {
        // ratio 1: bitwise the default specimen
        CHECK(one.bonds.section[b].k_axial == iso.bonds.section[b].k_axial);
        CHECK(one.bonds.section[b].k_torsion == iso.bonds.section[b].k_torsion);
        CHECK(one.bonds.limits[b].tensile == iso.bonds.limits[b].tensile);
        const BondSection &a = aniso.bonds.section[b], &s = iso.bonds.section[b];
        const BondLimits &la = aniso.bonds.limits[b], &ls = iso.bonds.limits[b];
        if (in_section(iso, b)) {
            ++ring;
            // E and G scale together (same Poisson ratio), the geometry does not
            CHECK(a.L0 == s.L0);
            CHECK(a.k_axial == Approx(re * s.k_axial).epsilon(1e-12));
            CHECK(a.k_torsion == Approx(re * s.k_torsion).epsilon(1e-12));
            CHECK(a.k_near == Approx(re * s.k_near).epsilon(1e-12));
            // the same normal draws: every strength scaled, so the means scale and the CoVs stay
            CHECK(la.compressive == Approx(rs * ls.compressive).epsilon(1e-15));
            CHECK(la.tensile == Approx(rs * ls.tensile).epsilon(1e-15));
            CHECK(la.shear == Approx(rs * ls.shear).epsilon(1e-15));
        } else {
            ++axial;
            CHECK(a.k_axial == s.k_axial);
            CHECK(a.k_near == s.k_near);
            CHECK(la.compressive == ls.compressive);
            CHECK(la.tensile == ls.tensile);
            CHECK(la.shear == ls.shear);
        }
    }
    CHECK(ring == info.ring_bonds);
    CHECK(axial == info.axial_bonds);
    // validation names the field, the rule and the value
    CHECK_THROWS_WITH(validate(small_specimen(0.0, 1.0)),
                      Catch::Contains("specimen.transverse_modulus_ratio") && Catch::Contains("> 0"));
    CHECK_THROWS_WITH(validate(small_specimen(1.0, -0.5)),
                      Catch::Contains("specimen.transverse_strength_ratio") && Catch::Contains("-0.5"));
}

TEST_CASE("transverse anisotropy: compression stiffness is exactly the ratio x the isotropic one, bending changes less",
          "[specimen][transverse]") {
    const Stiffness iso = network_stiffness(1.0);
    INFO("isotropic: bending " << iso.bending << " N/m, compression " << iso.compression << " N/m");
    double prev_bending = 0;
    for (double r : {0.05, 0.2, 0.5, 2.0}) {
        const Stiffness k = network_stiffness(r);
        INFO("ratio " << r << ": bending x" << k.bending / iso.bending << ", compression x" << k.compression / iso.compression);
        // (2) in the header: exact but for the sparse solve's round-off (its residual is ~1e-12 relative)
        CHECK(k.compression / iso.compression == Approx(r).epsilon(1e-8));
        // bending: the axial bonds carry the beam; the softer rings let the sections flatten under the
        // load and over the supports, so it falls with the ratio, but by less than the ratio
        if (r < 1) {
            CHECK(k.bending < iso.bending);
            CHECK(k.bending / iso.bending > r);
        } else {
            CHECK(k.bending > iso.bending);
            CHECK(k.bending / iso.bending < r);
        }
        CHECK(k.bending > prev_bending);
        prev_bending = k.bending;
    }
}

TEST_CASE("transverse anisotropy: weaker rings break first at the scaled travel, the curve before is the isotropic one",
          "[specimen][transverse]") {
    MaterialSpec mat;
    mat.strength.cov_compressive = mat.strength.cov_tensile = mat.strength.cov_shear = 0.0;
    CompressionProtocol p;
    p.end_deflection = 0.15;
    p.unload = false;
    p.sample_every = 5e-4;
    const double rs = 0.5;
    const TestRun iso = run_compression(small_specimen(1.0, 1.0), mat, p, 1);
    const TestRun weak = run_compression(small_specimen(1.0, rs), mat, p, 1);
    REQUIRE(!iso.breaks.empty());
    REQUIRE(!weak.breaks.empty());
    const double t_iso = iso.breaks.front().time, t_weak = weak.breaks.front().time;
    INFO("first break: isotropic at t " << t_iso << " s (bond " << iso.breaks.front().bond << "), rings at " << rs
                                        << " of the strength at t " << t_weak << " s");
    CHECK(t_weak < t_iso);
    // with CoV 0 every ring bond has the same strength; the first to break in sideward compression is a
    // ring bond (the ring's bending), in both runs
    Simulation probe;
    (void)build_specimen(small_specimen(1.0, 1.0), mat.bond, mat.strength, 1, probe);
    CHECK(in_section(probe, iso.breaks.front().bond));
    CHECK(in_section(probe, weak.breaks.front().bond));
    // (3): bitwise the same curve until the weaker run's first break
    std::size_t same = 0;
    for (std::size_t k = 0; k < std::min(iso.curve.size(), weak.curve.size()) && weak.curve[k].time < t_weak; ++k) {
        CHECK(weak.curve[k].force == iso.curve[k].force);
        ++same;
    }
    CHECK(same >= 10);
    // the plate travel at the first break scales with the strength: the network is linear up to it, so
    // the ring bonds' stress is proportional to the sections' deformation, which is the plate travel
    // (constant speed from contact: the time) less the plates' Hertz overlap (~ F^(2/3), microns
    // against the 0.65-1.3 mm of travel here). Tolerance 1 %: that overlap and the step in which the
    // stress ratio crosses 1. (Not the plate force: with equal strengths all ring bonds of the specimen
    // reach theirs within two steps and the force falls to zero at once, so it is known only to a
    // sample before the break.)
    CHECK(t_weak / t_iso == Approx(rs).epsilon(0.01));
}
