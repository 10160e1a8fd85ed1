// Initial stiffness of a specimen's bonded network from the linear static solution (core/linear_static.h):
// three-point bending and sideward compression with point loads, as test_pith_core and
// test_transverse_bonds compare them across specimen options.
#pragma once

#include "core/lab.h"
#include "core/linear_static.h"
#include "core/specimen.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace stalk::testing {

/// The default specimen cut to `length` [m] (its mass in proportion: the same apparent density).
inline SpecimenSpec short_specimen(double length) {
    SpecimenSpec spec;
    spec.mass *= length / spec.length;
    spec.length = length;
    return spec;
}

/// Particles whose top (bottom) is within 1e-9 m of the highest (lowest) z, restricted to sections in [s0, s1].
inline std::vector<std::uint32_t> extreme(const Simulation& sim, bool top, int s0, int s1) {
    double zx = top ? -INFINITY : INFINITY;
    for (std::size_t p = 0; p < sim.state.size(); ++p) zx = top ? std::max(zx, sim.state.x[p].z()) : std::min(zx, sim.state.x[p].z());
    std::vector<std::uint32_t> out;
    for (std::size_t p = 0; p < sim.state.size(); ++p)
        if (std::abs(sim.state.x[p].z() - zx) < 1e-9 && sim.state.group[p] >= s0 && sim.state.group[p] <= s1)
            out.push_back(static_cast<std::uint32_t>(p));
    return out;
}

/// Initial stiffness [N/m] of the network: unit downward load split over the `loaded` particles, the
/// `supported` ones fixed in z; u_x, u_y at two supported particles remove the in-plane rigid motions.
inline double stiffness(const Simulation& sim, const std::vector<std::uint32_t>& loaded,
                        const std::vector<std::uint32_t>& supported) {
    return 1.0 / linear_static_compliance(sim, loaded, -Vec3::UnitZ(), supported,
                                          planar_rigid_constraints(supported.front(), supported.back()));
}

struct Stiffness {
    double bending = 0, compression = 0;
};
/// The specimen built with the default material (seed 1): three-point bending loads the top of the middle
/// section and supports the bottom of the end sections; sideward compression loads the top line against
/// the bottom line over the whole length.
inline Stiffness network_stiffness(const SpecimenSpec& spec) {
    Simulation sim;
    MaterialSpec mat;
    const SpecimenInfo info = build_specimen(spec, mat.bond, mat.strength, 1, sim);
    const int last = static_cast<int>(info.sections) - 1, mid = last / 2;
    Stiffness k;
    std::vector<std::uint32_t> sup = extreme(sim, false, 0, 0), right = extreme(sim, false, last, last);
    sup.insert(sup.end(), right.begin(), right.end());
    k.bending = stiffness(sim, extreme(sim, true, mid, mid), sup);
    k.compression = stiffness(sim, extreme(sim, true, 0, last), extreme(sim, false, 0, last));
    return k;
}

}  // namespace stalk::testing
