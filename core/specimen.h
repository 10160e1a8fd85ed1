// The corn-stalk internode as a hollow bonded-sphere tube (physics.md §3).
//
// The seed paper uses "a hollow DEM geometrical structure with 18 particles" per cross-section
// (Kovács et al.; the layout paper could not be read). Two readings are offered:
//   ring18    (default): one ring of n equal touching spheres per cross-section, rind only.
//             Touching on a ring of centre radius r_c: d = 2 r_c sin(pi/n); outer diameter D = 2 r_c + d,
//             so d = D sin(pi/n) / (1 + sin(pi/n)); for D = 18.2 mm, n = 18: d = 2.693 mm.
//   hexagon18: a 19-sphere hexagonal disc (1 + 6 + 12) with the centre removed, D = 5 d (d = 3.64 mm).
// Cross-sections are stacked in contact along the axis (spacing d); the number of sections is the
// nearest integer to L / d (46 rings, 828 spheres for the default). The specimen axis is global x,
// centred at the origin; the cross-section lies in y-z. The particle density is chosen so the total
// mass equals the measured mass. Group tag of every particle = index of its cross-section.
#pragma once

#include "core/bond_strength.h"
#include "core/simulation.h"

#include <cstdint>
#include <string>

namespace stalk {

enum class SpecimenLayout { Ring18, Hexagon18 };
std::string to_string(SpecimenLayout l);
SpecimenLayout specimen_layout_from_string(const std::string& s);  ///< "ring18", "hexagon18"

struct SpecimenSpec {
    double diameter = 18.2e-3;   ///< outer diameter D [m] (seed Table 1: 18.2 mm)
    double length = 123.9e-3;    ///< internode length [m] (seed Table 1: 123.9 mm)
    double mass = 32.9e-3;       ///< internode mass [kg] (seed Table 1: 32.9 g); sets the particle density
    double moisture = 0.5168;    ///< moisture content, wet basis [-] (seed Table 1: 51.68 %); recorded only
    SpecimenLayout layout = SpecimenLayout::Ring18;
    int ring_particles = 18;     ///< spheres per ring (ring18 layout only) [-], >= 6
    bool ring_bonds = true;      ///< bond neighbours within a cross-section
    bool axial_bonds = true;     ///< bond each sphere to the same sphere of the next cross-section
    bool diagonal_bonds = false; ///< also bond to the two circumferential neighbours of the next section (ring18)
    /// Pith core [-], >= 0; default 0 = hollow tube (no pith particles at all). When > 0: one pith sphere
    /// per cross-section on the axis (radius = the rind spheres'), bonded by radial "spoke" bonds to every
    /// sphere of the innermost ring of its section (ring18: the ring; hexagon18: the inner six) and axially
    /// to the pith spheres of the neighbouring sections. Pith bonds: Young's modulus = ratio x the rind
    /// bond modulus, strengths (means; the same CoVs and draws rule) = ratio x the rind's (the pith fails
    /// at the rind's failure strain), same Poisson ratio, bond radius rule, damping, softening.
    /// Literature: rind/pith modulus ~17 (ratio ~0.06, physics.md §5). Mass: the pith sphere of a section
    /// carries the pith cylinder inside the rind at kPithDensityRatio of the rind's apparent density;
    /// the rind and pith masses together equal `mass`.
    double pith_modulus_ratio = 0;
    /// Transverse anisotropy of the rind [-], > 0; default 1 = isotropic (as the seed model). The bonds
    /// within a cross-section (ring18: the ring bonds, circumferential; hexagon18: the in-plane bonds) run
    /// across the fibres of the rind, the axial and diagonal bonds along them. The in-section bonds get
    /// transverse_modulus_ratio x the bond Young's modulus (the shear modulus follows through the same
    /// Poisson ratio) and transverse_strength_ratio x the drawn strengths (all three; the same normal draws,
    /// so the means scale and the CoVs stay). Fibrous plant tissue and wood: transverse modulus and
    /// strength well below the longitudinal ones (wood E_T/E_L ~ 0.05-0.1). A ratio of exactly 1 leaves
    /// the bonds untouched (bitwise the seed model).
    double transverse_modulus_ratio = 1;
    double transverse_strength_ratio = 1;
};
/// Apparent density of the pith over that of the rind [-] (maize: pith ~0.1-0.2 g/cm³, rind ~1.2 g/cm³).
constexpr double kPithDensityRatio = 0.1;
void validate(const SpecimenSpec& s);

struct SpecimenInfo {
    std::size_t particles = 0, sections = 0;
    std::size_t ring_bonds = 0, axial_bonds = 0, diagonal_bonds = 0;
    std::size_t pith_particles = 0, pith_bonds = 0;  ///< pith core (0 without one)
    double pith_mass = 0;           ///< total mass of the pith spheres [kg]
    double sphere_radius = 0;       ///< [m]
    double ring_radius = 0;         ///< radius of the sphere centres (ring18) / of the outer ring (hexagon) [m]
    double density = 0;             ///< rind particle density that matches the mass [kg/m³]
    double model_length = 0;        ///< end-to-end length of the model, sections * d [m]
    StrengthDrawReport strengths;   ///< draw statistics (bonds broken from the start etc.)
    std::uint64_t seed = 0;         ///< seed of the strength draws
};

/// Add the specimen's particles and bonds to `sim` (particles appended; bonds drawn with `seed`).
SpecimenInfo build_specimen(const SpecimenSpec& spec, const BondMaterial& bond, const StrengthSpec& strength,
                            std::uint64_t seed, Simulation& sim);

}  // namespace stalk
