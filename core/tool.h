// Rigid tools: plane, finite cylinder, blade. A tool either follows a prescribed piecewise-constant
// velocity programme or is a free rigid body turning about a fixed pivot under gravity (pendulum).
//
// Geometry is given in the tool's local frame and placed by its pose (origin, rotation):
//   Plane    : the plane z_local = 0 through the origin, contact on its +z side, optionally finite
//              (half extents along local x and y; 0 = infinite).
//   Cylinder : axis along local x through the origin, radius `radius`, half length `half_length`
//              (ends are hemispherical caps: a capsule; the supports and anvil are long enough that the
//              ends are never touched).
//   Blade    : a knife: the rectangle {|x| <= half_length, 0 <= y <= height, z = 0} swept by a sphere of
//              radius thickness/2. The cutting edge is the line y = 0 (edge radius = thickness/2).
#pragma once

#include "core/hertz_mindlin.h"
#include "core/particle_state.h"

#include <string>
#include <vector>

namespace stalk {

enum class ToolShape { Plane, Cylinder, Blade };
std::string to_string(ToolShape s);

struct ToolGeometry {
    ToolShape shape = ToolShape::Plane;
    double radius = 0;       ///< cylinder radius [m]
    double half_length = 0;  ///< cylinder / blade half length along local x [m]; plane half extent x (0 = infinite)
    double half_width = 0;   ///< plane half extent along local y [m] (0 = infinite)
    double height = 0;       ///< blade height from the edge along local +y [m]
    double thickness = 0;    ///< blade thickness [m] (edge radius = thickness/2)
};

/// A segment of constant velocity in a prescribed programme.
struct MotionSegment {
    double duration = 0;         ///< [s]
    Vec3 velocity = Vec3::Zero();  ///< [m/s]
};

/// Free rigid rotation about a fixed pivot axis under gravity.
struct PendulumSpec {
    Vec3 pivot = Vec3::Zero();      ///< point on the pivot axis [m]
    Vec3 axis = Vec3::UnitX();      ///< pivot axis (unit) [-]
    double inertia = 0;             ///< moment of inertia about the pivot axis [kg·m²]
    double mass = 0;                ///< total mass of the pendulum [kg]
    Vec3 centre_of_mass = Vec3::Zero();  ///< initial centre-of-mass position [m]
    double omega0 = 0;              ///< initial angular velocity about `axis` [rad/s]
};

struct Tool {
    std::string name;
    ToolGeometry geometry;
    ContactMaterial material;
    Vec3 origin = Vec3::Zero();           ///< pose: position of the local origin [m]
    Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  ///< pose: local -> global
    bool is_pendulum = false;
    std::vector<MotionSegment> programme;  ///< prescribed motion (ignored for a pendulum); at rest after the last segment
    PendulumSpec pendulum;
    /// Series spring of a testing machine (prescribed tools only): compliance [m/N] >= 0 along
    /// `spring_axis`; 0 = rigid (the tool is the programme-driven crosshead). When > 0 the programme
    /// drives the crosshead and the tool is a body of mass `body_mass` on a spring of stiffness
    /// 1/compliance with a parallel damper at critical damping of that spring (no steady lag: the
    /// damper sees only the tool's velocity relative to the crosshead). Across the axis the tool
    /// follows the crosshead rigidly. Spring and damper are integrated implicitly (stable for any
    /// compliance); the contact force is explicit, stable when the body is at least as heavy as the
    /// particles it touches (the laboratory gives it the specimen's mass).
    double compliance = 0;
    Vec3 spring_axis = Vec3::UnitZ();  ///< unit axis of the machine spring [-]
    double body_mass = 0;              ///< [kg], > 0 when compliance > 0
    // state
    double angle = 0;           ///< pendulum rotation from the initial pose [rad]
    double omega = 0;           ///< pendulum angular velocity [rad/s]
    Vec3 displacement = Vec3::Zero();  ///< prescribed tool: displacement from the initial pose [m]
    Vec3 crosshead = Vec3::Zero();     ///< prescribed tool: programme displacement of the crosshead [m] (= displacement when rigid)
    double body_velocity = 0;          ///< compliant tool: velocity along spring_axis [m/s] (set from the programme at initialisation)
    Vec3 force = Vec3::Zero();   ///< force the particles exert on the tool, last step [N]
    Vec3 torque = Vec3::Zero();  ///< torque of that force about `origin` (prescribed) or the pivot (pendulum) [N·m]
    double work_on_particles = 0;  ///< work done by the tool on the particles so far [J]
    std::vector<Vec3> springs;      ///< tangential spring per particle (contact history)
    std::vector<std::uint8_t> touching;

    Vec3 initial_origin = Vec3::Zero();
    Eigen::Matrix3d initial_rotation = Eigen::Matrix3d::Identity();
    Vec3 initial_com = Vec3::Zero();

    /// Velocity of the tool at a global point [m/s] at time t.
    Vec3 velocity_at(const Vec3& point, double t) const;
    /// Prescribed translational velocity at time t (zero for a pendulum).
    Vec3 programme_velocity(double t) const;
    /// Mechanical energy of a pendulum: kinetic + gravitational potential relative to the start [J].
    double pendulum_energy(const Vec3& gravity) const;
    /// Advance the pose by dt (prescribed: programme; compliant: crosshead by the programme, the tool by the
    /// spring, damper and `force`; pendulum: leapfrog with gravity and `torque`).
    void advance(double t, double dt, const Vec3& gravity);

    /// Closest point on the tool surface core and outward normal for a sphere centre p.
    /// Returns false when p is farther than `range` from the surface core.
    bool closest(const Vec3& p, double range, Vec3& normal, double& surface_distance) const;
};

void validate(const Tool& tool);

/// Factory helpers for the laboratory.
Tool make_plane(const std::string& name, const Vec3& point, const Vec3& normal, const ContactMaterial& mat);
Tool make_cylinder(const std::string& name, const Vec3& centre, const Vec3& axis, double radius, double half_length,
                   const ContactMaterial& mat);
/// Blade with its edge through `edge_centre` along `edge_dir`, extending along `back_dir` (perpendicular) for `height`.
Tool make_blade(const std::string& name, const Vec3& edge_centre, const Vec3& edge_dir, const Vec3& back_dir,
                double half_length, double height, double thickness, const ContactMaterial& mat);

}  // namespace stalk
