// Particle state of the DEM engine: spheres as struct-of-arrays.
//
// All quantities in SI units (m, kg, s, N, N·m). Orientation is a unit quaternion that maps
// body-frame vectors to the global frame. Spheres have isotropic inertia (I = 2/5 m R² unless
// set otherwise), so the rotational equation of motion has no gyroscopic term.
#pragma once

#include "core/aligned_vector.h"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

namespace stalk {

using Vec3 = Eigen::Vector3d;
using Quat = Eigen::Quaterniond;

/// Index of a particle in ParticleState (typed so it is not mixed up with a bond index).
struct ParticleId {
    std::uint32_t value = 0;
};

/// Which degrees of freedom of a particle are not integrated from forces.
/// A fixed translation axis keeps its velocity component at the prescribed value
/// (zero by default: clamped); a fixed rotation keeps omega at the prescribed value.
enum DofFlags : std::uint8_t {
    kDofFree = 0,
    kFixX = 1u << 0,
    kFixY = 1u << 1,
    kFixZ = 1u << 2,
    kFixRot = 1u << 3,  ///< all three rotational DOF prescribed
    kFixTrans = kFixX | kFixY | kFixZ,
    kFixAll = kFixTrans | kFixRot,
};

struct ParticleState {
    // hot per-step arrays (cache-line aligned: a team's threads integrate whole chunks of particles and
    // must not share a line at the boundary of their parts)
    AlignedVector<Vec3> x;  ///< position of the centre [m]
    AlignedVector<Vec3> v;  ///< velocity [m/s] (at the half step in the leapfrog scheme)
    AlignedVector<Quat> q;  ///< orientation, body -> global, unit quaternion
    AlignedVector<Vec3> w;  ///< angular velocity, global frame [rad/s]
    AlignedVector<Vec3> f;  ///< accumulated force [N]
    AlignedVector<Vec3> t;  ///< accumulated torque [N·m]
    // per-particle constants
    std::vector<double> radius;   ///< [m]
    std::vector<double> mass;     ///< [kg]
    std::vector<double> inertia;  ///< scalar moment of inertia [kg·m²]
    std::vector<std::uint8_t> dof;  ///< DofFlags
    std::vector<Vec3> v_prescribed;  ///< velocity imposed on fixed translation axes [m/s]
    std::vector<Vec3> w_prescribed;  ///< angular velocity imposed when kFixRot [rad/s]
    /// Constant external force applied each step [N]. Simulation::run() (and step()) reads which
    /// particles carry one when it starts: a change made inside run()'s after_step callback takes
    /// effect at the next run() call.
    std::vector<Vec3> f_external;
    std::vector<Vec3> t_external;    ///< constant external torque applied each step [N·m] (as f_external)
    std::vector<std::int32_t> group;  ///< user tag (e.g. ring index) for output and selection

    std::size_t size() const { return x.size(); }

    /// Add a sphere at rest. `density` in kg/m³; inertia 2/5 m R². Returns its index.
    ParticleId add_sphere(const Vec3& position, double radius_m, double density_kg_m3, std::int32_t group_tag = 0) {
        const double m = density_kg_m3 * 4.0 / 3.0 * 3.14159265358979323846 * radius_m * radius_m * radius_m;
        return add_particle(position, radius_m, m, 0.4 * m * radius_m * radius_m, group_tag);
    }

    /// Add a particle with explicit mass [kg] and moment of inertia [kg·m²].
    ParticleId add_particle(const Vec3& position, double radius_m, double mass_kg, double inertia_kgm2,
                            std::int32_t group_tag = 0) {
        x.push_back(position);
        v.push_back(Vec3::Zero());
        q.push_back(Quat::Identity());
        w.push_back(Vec3::Zero());
        f.push_back(Vec3::Zero());
        t.push_back(Vec3::Zero());
        radius.push_back(radius_m);
        mass.push_back(mass_kg);
        inertia.push_back(inertia_kgm2);
        dof.push_back(kDofFree);
        v_prescribed.push_back(Vec3::Zero());
        w_prescribed.push_back(Vec3::Zero());
        f_external.push_back(Vec3::Zero());
        t_external.push_back(Vec3::Zero());
        group.push_back(group_tag);
        return ParticleId{static_cast<std::uint32_t>(x.size() - 1)};
    }
};

}  // namespace stalk
