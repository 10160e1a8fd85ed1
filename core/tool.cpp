#include "core/tool.h"

#include "core/validation.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace stalk {

std::string to_string(ToolShape s) {
    switch (s) {
        case ToolShape::Plane: return "plane";
        case ToolShape::Cylinder: return "cylinder";
        case ToolShape::Blade: return "blade";
    }
    return "unknown";
}

namespace {
Eigen::Matrix3d frame_from(const Vec3& ex_in, const Vec3& ey_hint) {
    const Vec3 ex = ex_in.normalized();
    Vec3 ey = ey_hint - ey_hint.dot(ex) * ex;
    if (ey.norm() < 1e-12) throw std::invalid_argument("tool frame: directions must not be parallel");
    ey.normalize();
    Eigen::Matrix3d R;
    R.col(0) = ex;
    R.col(1) = ey;
    R.col(2) = ex.cross(ey);
    return R;
}
Eigen::Matrix3d axis_angle(const Vec3& axis, double angle) {
    return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}
}  // namespace

Vec3 Tool::programme_velocity(double t) const {
    if (is_pendulum) return Vec3::Zero();
    double t0 = 0;
    for (const MotionSegment& s : programme) {
        if (t < t0 + s.duration) return s.velocity;
        t0 += s.duration;
    }
    return Vec3::Zero();
}

Vec3 Tool::velocity_at(const Vec3& point, double t) const {
    if (!is_pendulum) {
        if (compliance > 0) {
            const Vec3 vp = programme_velocity(t);
            return vp + (body_velocity - vp.dot(spring_axis)) * spring_axis;
        }
        return programme_velocity(t);
    }
    return omega * pendulum.axis.cross(point - pendulum.pivot);
}

double Tool::pendulum_energy(const Vec3& gravity) const {
    if (!is_pendulum) return 0;
    const Vec3 com = pendulum.pivot + axis_angle(pendulum.axis, angle) * (initial_com - pendulum.pivot);
    return 0.5 * pendulum.inertia * omega * omega - pendulum.mass * gravity.dot(com - initial_com);
}

void Tool::advance(double t, double dt, const Vec3& gravity) {
    if (!is_pendulum && compliance > 0) {
        // m (w' - w)/dt = -k r' - c (w' - v_h) + F_a, r' = r + (w' - v_h) dt (r: tool ahead of the crosshead
        // along the axis): implicit in the spring and the damper, explicit in the contact force.
        const Vec3 vp = programme_velocity(t);
        const Vec3& a = spring_axis;
        const double vh = vp.dot(a), k = 1.0 / compliance, m = body_mass;
        const double c = 2.0 * std::sqrt(k * m);
        const double r = (displacement - crosshead).dot(a);
        const double w = (m / dt * body_velocity - k * r + (k * dt + c) * vh + force.dot(a)) / (m / dt + c + k * dt);
        body_velocity = w;
        crosshead += vp * dt;
        displacement = crosshead + (r + (w - vh) * dt) * a;
        origin = initial_origin + displacement;
        return;
    }
    if (!is_pendulum) {
        const Vec3 dx = programme_velocity(t) * dt;
        displacement += dx;
        crosshead += dx;
        origin += dx;
        return;
    }
    // leapfrog: omega at half steps, angle at whole steps; torque = contacts + gravity about the pivot
    const Eigen::Matrix3d R = axis_angle(pendulum.axis, angle);
    const Vec3 com = pendulum.pivot + R * (initial_com - pendulum.pivot);
    const double tau = torque.dot(pendulum.axis) + (com - pendulum.pivot).cross(pendulum.mass * gravity).dot(pendulum.axis);
    omega += tau / pendulum.inertia * dt;
    angle += omega * dt;
    const Eigen::Matrix3d Rn = axis_angle(pendulum.axis, angle);
    origin = pendulum.pivot + Rn * (initial_origin - pendulum.pivot);
    rotation = Rn * initial_rotation;
}

bool Tool::closest(const Vec3& p, double range, Vec3& normal, double& surface_distance) const {
    const Vec3 local = rotation.transpose() * (p - origin);
    Vec3 core_point;  // closest point of the tool's core (plane, axis segment or rectangle), local frame
    double skin = 0;  // surface offset from the core
    switch (geometry.shape) {
        case ToolShape::Plane: {
            if (geometry.half_length > 0 && std::abs(local.x()) > geometry.half_length) return false;
            if (geometry.half_width > 0 && std::abs(local.y()) > geometry.half_width) return false;
            // one-sided: a sphere centre behind the plane by more than `range` is ignored
            if (local.z() > range || local.z() < -range) return false;
            normal = rotation.col(2);
            surface_distance = local.z();
            return true;
        }
        case ToolShape::Cylinder:
            core_point = Vec3(std::clamp(local.x(), -geometry.half_length, geometry.half_length), 0, 0);
            skin = geometry.radius;
            break;
        case ToolShape::Blade:
            core_point = Vec3(std::clamp(local.x(), -geometry.half_length, geometry.half_length),
                              std::clamp(local.y(), 0.0, geometry.height), 0);
            skin = 0.5 * geometry.thickness;
            break;
    }
    const Vec3 d = local - core_point;
    const double dist = d.norm();
    if (dist - skin > range) return false;
    if (dist < 1e-15) return false;  // centre on the core: direction undefined (deep penetration)
    normal = rotation * (d / dist);
    surface_distance = dist - skin;
    return true;
}

void validate(const Tool& tool) {
    const std::string p = "tools/" + tool.name;
    validate(tool.material, p + ".material");
    const ToolGeometry& g = tool.geometry;
    switch (g.shape) {
        case ToolShape::Plane:
            require_at_least(p + ".half_length", g.half_length, 0);
            require_at_least(p + ".half_width", g.half_width, 0);
            break;
        case ToolShape::Cylinder:
            require_positive(p + ".radius", g.radius);
            require_positive(p + ".half_length", g.half_length);
            break;
        case ToolShape::Blade:
            require_positive(p + ".half_length", g.half_length);
            require_positive(p + ".height", g.height);
            require_positive(p + ".thickness", g.thickness);
            break;
    }
    for (const MotionSegment& s : tool.programme) {
        require_at_least(p + ".programme.duration", s.duration, 0);
        for (int k = 0; k < 3; ++k) require_finite(p + ".programme.velocity", s.velocity[k]);
    }
    require_at_least(p + ".compliance", tool.compliance, 0.0);
    if (tool.compliance > 0) {
        if (tool.is_pendulum) fail_field(p + ".compliance", "0 for a pendulum", tool.compliance);
        require_positive(p + ".body_mass", tool.body_mass);
        if (std::abs(tool.spring_axis.norm() - 1.0) > 1e-9)
            fail_field(p + ".spring_axis", "a unit vector (norm)", tool.spring_axis.norm());
    }
    if (tool.is_pendulum) {
        require_positive(p + ".pendulum.inertia", tool.pendulum.inertia);
        require_positive(p + ".pendulum.mass", tool.pendulum.mass);
        if (std::abs(tool.pendulum.axis.norm() - 1.0) > 1e-9)
            fail_field(p + ".pendulum.axis", "a unit vector (norm)", tool.pendulum.axis.norm());
    }
}

static Tool base_tool(const std::string& name, const ContactMaterial& mat) {
    Tool t;
    t.name = name;
    t.material = mat;
    return t;
}

Tool make_plane(const std::string& name, const Vec3& point, const Vec3& normal, const ContactMaterial& mat) {
    Tool t = base_tool(name, mat);
    t.geometry.shape = ToolShape::Plane;
    const Vec3 n = normal.normalized();
    const Vec3 hint = std::abs(n.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
    const Vec3 ex = (hint - hint.dot(n) * n).normalized();
    t.rotation.col(0) = ex;
    t.rotation.col(1) = n.cross(ex);
    t.rotation.col(2) = n;
    t.origin = point;
    t.initial_origin = point;
    t.initial_rotation = t.rotation;
    return t;
}

Tool make_cylinder(const std::string& name, const Vec3& centre, const Vec3& axis, double radius, double half_length,
                   const ContactMaterial& mat) {
    Tool t = base_tool(name, mat);
    t.geometry.shape = ToolShape::Cylinder;
    t.geometry.radius = radius;
    t.geometry.half_length = half_length;
    const Vec3 a = axis.normalized();
    t.rotation = frame_from(a, std::abs(a.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY());
    t.origin = centre;
    t.initial_origin = centre;
    t.initial_rotation = t.rotation;
    return t;
}

Tool make_blade(const std::string& name, const Vec3& edge_centre, const Vec3& edge_dir, const Vec3& back_dir,
                double half_length, double height, double thickness, const ContactMaterial& mat) {
    Tool t = base_tool(name, mat);
    t.geometry.shape = ToolShape::Blade;
    t.geometry.half_length = half_length;
    t.geometry.height = height;
    t.geometry.thickness = thickness;
    t.rotation = frame_from(edge_dir, back_dir);
    t.origin = edge_centre;
    t.initial_origin = edge_centre;
    t.initial_rotation = t.rotation;
    return t;
}

}  // namespace stalk
