#include "core/specimen.h"

#include "core/seeding.h"
#include "core/validation.h"

#include <cmath>
#include <stdexcept>

namespace stalk {

std::string to_string(SpecimenLayout l) { return l == SpecimenLayout::Ring18 ? "ring18" : "hexagon18"; }

SpecimenLayout specimen_layout_from_string(const std::string& s) {
    if (s == "ring18") return SpecimenLayout::Ring18;
    if (s == "hexagon18") return SpecimenLayout::Hexagon18;
    throw std::invalid_argument("specimen.layout must be one of ring18, hexagon18 (got '" + s + "')");
}

void validate(const SpecimenSpec& s) {
    require_positive("specimen.diameter", s.diameter);
    require_positive("specimen.length", s.length);
    require_positive("specimen.mass", s.mass);
    require_closed_interval("specimen.moisture", s.moisture, 0.0, 1.0);
    if (s.layout == SpecimenLayout::Ring18 && s.ring_particles < 6)
        fail_field("specimen.ring_particles", ">= 6", s.ring_particles);
    require_at_least("specimen.pith_modulus_ratio", s.pith_modulus_ratio, 0.0);
    require_positive("specimen.transverse_modulus_ratio", s.transverse_modulus_ratio);
    require_positive("specimen.transverse_strength_ratio", s.transverse_strength_ratio);
    if (!s.ring_bonds && !s.axial_bonds && !s.diagonal_bonds)
        throw std::invalid_argument("specimen: at least one of ring_bonds, axial_bonds, diagonal_bonds must be true");
}

namespace {
/// In-section sphere centres (y, z) for the layout, and the sphere diameter.
std::vector<Eigen::Vector2d> section_layout(const SpecimenSpec& s, double& d, double& ring_radius) {
    std::vector<Eigen::Vector2d> pts;
    if (s.layout == SpecimenLayout::Ring18) {
        const int n = s.ring_particles;
        const double sn = std::sin(M_PI / n);
        d = s.diameter * sn / (1.0 + sn);
        ring_radius = 0.5 * (s.diameter - d);
        for (int k = 0; k < n; ++k) {
            const double a = 2.0 * M_PI * k / n;
            pts.emplace_back(ring_radius * std::cos(a), ring_radius * std::sin(a));
        }
    } else {
        d = s.diameter / 5.0;
        ring_radius = 2.0 * d;
        // hexagonal disc of radius 2 (in units of d), centre removed: 6 at distance d, 12 on the outer hexagon
        for (int k = 0; k < 6; ++k) {
            const double a = M_PI / 3.0 * k;
            pts.emplace_back(d * std::cos(a), d * std::sin(a));
        }
        for (int k = 0; k < 6; ++k) {
            const double a = M_PI / 3.0 * k, b = M_PI / 3.0 * (k + 1);
            const Eigen::Vector2d c0(2 * d * std::cos(a), 2 * d * std::sin(a));
            const Eigen::Vector2d c1(2 * d * std::cos(b), 2 * d * std::sin(b));
            pts.push_back(c0);
            pts.push_back(0.5 * (c0 + c1));
        }
    }
    return pts;
}
}  // namespace

SpecimenInfo build_specimen(const SpecimenSpec& spec, const BondMaterial& bond, const StrengthSpec& strength,
                            std::uint64_t seed, Simulation& sim) {
    validate(spec);
    validate(bond);
    validate(strength);
    SpecimenInfo info;
    double d = 0;
    const std::vector<Eigen::Vector2d> pts = section_layout(spec, d, info.ring_radius);
    const int per = static_cast<int>(pts.size());
    const int sections = std::max(2, static_cast<int>(std::lround(spec.length / d)));
    const double R = 0.5 * d;
    const std::size_t n = static_cast<std::size_t>(per) * sections;
    const bool pith = spec.pith_modulus_ratio > 0;
    info.sphere_radius = R;
    info.sections = static_cast<std::size_t>(sections);
    info.particles = n;
    info.model_length = sections * d;
    info.seed = seed;
    // Rind spheres share the rind mass; with a pith, each section's pith sphere carries the pith cylinder
    // inside the rind (radius r_in = innermost centre radius - R) at kPithDensityRatio of the rind's
    // apparent density (rind: the annulus r_in..D/2). Pith mass fraction of a section:
    // q = k A_p / (k A_p + A_r), A_p = pi r_in^2, A_r = pi ((D/2)^2 - r_in^2).
    double inner = INFINITY;
    for (const auto& p : pts) inner = std::min(inner, p.norm());
    const double r_in = std::max(0.0, inner - R);
    const double A_p = M_PI * r_in * r_in, A_r = M_PI * (0.25 * spec.diameter * spec.diameter - r_in * r_in);
    const double q = pith ? kPithDensityRatio * A_p / (kPithDensityRatio * A_p + A_r) : 0.0;
    const double sphere_volume = 4.0 / 3.0 * M_PI * R * R * R;
    info.density = pith ? (1.0 - q) * spec.mass / (static_cast<double>(n) * sphere_volume)
                        : spec.mass / (static_cast<double>(n) * 4.0 / 3.0 * M_PI * R * R * R);  // (as before the pith)
    const double pith_density = pith ? q * spec.mass / (static_cast<double>(sections) * sphere_volume) : 0.0;
    const std::uint32_t base = static_cast<std::uint32_t>(sim.state.size());
    for (int s = 0; s < sections; ++s) {
        const double x = (s - 0.5 * (sections - 1)) * d;
        for (const auto& p : pts) sim.state.add_sphere(Vec3(x, p.x(), p.y()), R, info.density, s);
    }
    const std::uint32_t pith_base = static_cast<std::uint32_t>(sim.state.size());
    if (pith) {
        for (int s = 0; s < sections; ++s) {
            const double x = (s - 0.5 * (sections - 1)) * d;
            sim.state.add_sphere(Vec3(x, 0, 0), R, pith_density, s);
            info.pith_mass += sim.state.mass.back();
        }
        info.pith_particles = static_cast<std::size_t>(sections);
    }
    // bonds: pairs at centre distance d (within a section, within 1e-6 relative) and between sections
    std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs;
    std::vector<bool> in_section;  // the pair lies within a cross-section (across the fibres)
    const double tol = 1e-6 * d;
    for (int s = 0; s < sections; ++s) {
        const std::uint32_t off = base + static_cast<std::uint32_t>(s * per);
        if (spec.ring_bonds)
            for (int a = 0; a < per; ++a)
                for (int b = a + 1; b < per; ++b)
                    if (std::abs((pts[a] - pts[b]).norm() - d) < tol) {
                        pairs.emplace_back(off + a, off + b);
                        in_section.push_back(true);
                        ++info.ring_bonds;
                    }
        if (s + 1 == sections) continue;
        const std::uint32_t nxt = off + static_cast<std::uint32_t>(per);
        for (int a = 0; a < per; ++a) {
            if (spec.axial_bonds) {
                pairs.emplace_back(off + a, nxt + a);
                in_section.push_back(false);
                ++info.axial_bonds;
            }
            if (spec.diagonal_bonds)
                for (int b = 0; b < per; ++b)
                    if (b != a && std::abs((pts[a] - pts[b]).norm() - d) < tol) {
                        pairs.emplace_back(off + a, nxt + b);
                        in_section.push_back(false);
                        ++info.diagonal_bonds;
                    }
        }
    }
    const std::vector<BondStrength> draws = draw_bond_strengths(strength, seed, pairs.size(), &info.strengths);
    // transverse anisotropy: the in-section bonds' modulus and strengths scaled (ratio 1: untouched)
    const bool aniso_e = spec.transverse_modulus_ratio != 1.0, aniso_s = spec.transverse_strength_ratio != 1.0;
    BondMaterial transverse_bond = bond;
    transverse_bond.youngs_modulus *= spec.transverse_modulus_ratio;
    const double fs = spec.transverse_strength_ratio;
    for (std::size_t k = 0; k < pairs.size(); ++k) {
        BondLimits lim{draws[k].compressive, draws[k].tensile, draws[k].shear};
        if (aniso_s && in_section[k]) lim = BondLimits{fs * lim.compressive, fs * lim.tensile, fs * lim.shear};
        sim.bonds.add(sim.state, pairs[k].first, pairs[k].second, aniso_e && in_section[k] ? transverse_bond : bond,
                      lim);
    }
    if (pith) {
        // spokes to the innermost ring of the section, then the pith axis; drawn after (and independently
        // of) the rind bonds, so the rind's strengths are the same with and without a pith
        std::vector<std::pair<std::uint32_t, std::uint32_t>> pp;
        for (int s = 0; s < sections; ++s) {
            const std::uint32_t c = pith_base + static_cast<std::uint32_t>(s);
            const std::uint32_t off = base + static_cast<std::uint32_t>(s * per);
            for (int a = 0; a < per; ++a)
                if (std::abs(pts[a].norm() - inner) < tol) pp.emplace_back(c, off + a);
            if (s + 1 < sections) pp.emplace_back(c, c + 1);
        }
        BondMaterial pith_bond = bond;
        pith_bond.youngs_modulus = spec.pith_modulus_ratio * bond.youngs_modulus;
        StrengthSpec pith_strength = strength;
        pith_strength.mean_compressive *= spec.pith_modulus_ratio;
        pith_strength.mean_tensile *= spec.pith_modulus_ratio;
        pith_strength.mean_shear *= spec.pith_modulus_ratio;
        const std::vector<BondStrength> pd = draw_bond_strengths(pith_strength, derive_seed(seed, 0x9174), pp.size());
        for (std::size_t k = 0; k < pp.size(); ++k)
            sim.bonds.add(sim.state, pp[k].first, pp[k].second, pith_bond,
                          BondLimits{pd[k].compressive, pd[k].tensile, pd[k].shear});
        info.pith_bonds = pp.size();
    }
    return info;
}

}  // namespace stalk
