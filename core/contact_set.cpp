#include "core/contact_set.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace stalk {

void ContactSet::setup(const ParticleState& s, const ContactMaterial& particle_material, double skin) {
    if (!(skin > 0)) throw std::invalid_argument("contact.skin must be > 0 (got " + std::to_string(skin) + ")");
    material_ = particle_material;
    list_ = std::make_unique<NeighbourList>(skin);
    force_rebuild_ = true;
    moved_valid_ = false;
    tool_pairs_.clear();
    double r_min = INFINITY;
    for (double r : s.radius) r_min = std::min(r_min, r);
    tool_margin_ = std::isfinite(r_min) ? 0.5 * r_min : 0.0;
    tool_geometry_.clear();
}

namespace {
/// Lower bound of the distance from a sphere centre at x (radius r) to the positions where
/// Tool::closest can report a contact (gap < r); <= 0 inside them. 1-Lipschitz in the tool's local
/// coordinates of x, so it changes by at most the motion of x relative to the tool.
double contact_zone_distance(const Tool& tool, const Vec3& x, double r) {
    const Vec3 l = tool.rotation.transpose() * (x - tool.origin);
    const ToolGeometry& g = tool.geometry;
    switch (g.shape) {
        case ToolShape::Plane: {
            double e = std::abs(l.z()) - r;
            if (g.half_length > 0) e = std::max(e, std::abs(l.x()) - g.half_length);
            if (g.half_width > 0) e = std::max(e, std::abs(l.y()) - g.half_width);
            return e;
        }
        case ToolShape::Cylinder:
            return (l - Vec3(std::clamp(l.x(), -g.half_length, g.half_length), 0, 0)).norm() - g.radius - r;
        case ToolShape::Blade:
            return (l - Vec3(std::clamp(l.x(), -g.half_length, g.half_length), std::clamp(l.y(), 0.0, g.height), 0))
                       .norm() -
                   0.5 * g.thickness - r;
    }
    return -INFINITY;  // unknown shape: always a candidate
}

bool same_geometry(const ToolGeometry& a, const ToolGeometry& b) {
    return a.shape == b.shape && a.radius == b.radius && a.half_length == b.half_length &&
           a.half_width == b.half_width && a.height == b.height && a.thickness == b.thickness;
}
}  // namespace

void ContactSet::build_tool_lists(const ParticleState& s, const std::vector<Tool>& tools, std::size_t c) {
    const std::size_t p0 = c * kParticleChunk, p1 = std::min(n_, p0 + kParticleChunk);
    Vec3 centre = Vec3::Zero();
    for (std::size_t p = p0; p < p1; ++p) {
        x_tool_build_[p] = s.x[p];
        centre += s.x[p];
    }
    centre /= static_cast<double>(p1 - p0);
    double r2 = 0;
    for (std::size_t p = p0; p < p1; ++p) r2 = std::max(r2, (s.x[p] - centre).squaredNorm());
    chunk_centre_[c] = centre;
    chunk_radius_[c] = std::sqrt(r2);
    for (std::size_t k = 0; k < tools.size(); ++k) {
        ToolChunk& tc = tool_chunks_[k * n_chunks_ + c];
        tc.rotation = tools[k].rotation;
        tc.origin = tools[k].origin;
        tc.near.clear();
        for (std::size_t p = p0; p < p1; ++p)
            if (!(contact_zone_distance(tools[k], s.x[p], s.radius[p]) >= tool_margin_))  // NaN: a candidate
                tc.near.push_back(static_cast<std::uint32_t>(p));
    }
    chunk_listed_[c] = 1;
}

void ContactSet::rebuild(const ParticleState& s, const BondSet& bonds) {
    const auto old_pairs = list_->pairs();
    const auto old_springs = springs_;
    list_->build(s, [&bonds](std::uint32_t i, std::uint32_t j) { return bonds.bonded(i, j); });
    const auto& pairs = list_->pairs();
    carry_over(old_pairs, old_springs, pairs, springs_, Vec3(Vec3::Zero()));
    springs_next_.resize(springs_.size());
    pair_params_.resize(pairs.size());
    for (std::size_t k = 0; k < pairs.size(); ++k) {
        const auto [i, j] = pairs[k];
        pair_params_[k] = make_contact_pair(material_, material_, s.radius[i], s.radius[j], s.mass[i], s.mass[j]);
    }
    results_.assign(pairs.size(), PairResult{});
    pair_partials_.resize((pairs.size() + kPairChunk - 1) / kPairChunk);
    const std::size_t n = s.size();
    adj_offset_.assign(n + 1, 0);
    for (const auto& [i, j] : pairs) {
        ++adj_offset_[i + 1];
        ++adj_offset_[j + 1];
    }
    for (std::size_t p = 0; p < n; ++p) adj_offset_[p + 1] += adj_offset_[p];
    adj_entry_.assign(adj_offset_[n], 0);
    std::vector<std::uint32_t> fill(adj_offset_.begin(), adj_offset_.end() - 1);
    for (std::size_t k = 0; k < pairs.size(); ++k) {
        adj_entry_[fill[pairs[k].first]++] = static_cast<std::uint32_t>(2 * k);
        adj_entry_[fill[pairs[k].second]++] = static_cast<std::uint32_t>(2 * k + 1);
    }
    force_rebuild_ = false;
}

void ContactSet::prepare(const ParticleState& s, std::vector<Tool>& tools, bool particles) {
    // (set_if_changed: prepare and finish run on thread 0 between the steps; the others read these)
    set_if_changed(n_, s.size());
    set_if_changed(n_chunks_, (n_ + kParticleChunk - 1) / kParticleChunk);
    set_if_changed(particles_, particles && list_ != nullptr);
    set_if_changed(stale_, particles_ && (force_rebuild_ || list_->stale(s)));
    if (particles_ && !stale_) {
        // the check of the previous step (made after its integration, chunk by chunk) if it is known
        // to be of the current positions; else made here
        if (!moved_valid_ || moved_.size() != n_chunks_) {
            moved_.assign(n_chunks_, Moved{});
            for (std::size_t c = 0; c < n_chunks_; ++c) chunk_moved(s, c);
        }
        bool moved = false;
        for (std::size_t c = 0; c < n_chunks_ && !moved; ++c) moved = moved_[c].moved != 0;
        set_if_changed(stale_, moved);
    }
    if (moved_.size() != n_chunks_) moved_.assign(n_chunks_, Moved{});  // chunk_moved() writes every chunk
    set_if_changed(moved_valid_, false);
    set_if_changed(early_, particles_ && !stale_);
    if (rebuild_error_) rebuild_error_ = nullptr;
    if (rolling_.size() != n_) rolling_.assign(n_, Vec3::Zero());
    const double inf = std::numeric_limits<double>::infinity();
    if (tool_pairs_.size() != tools.size()) {
        tool_pairs_.assign(tools.size(), {});
        for (std::size_t k = 0; k < tools.size(); ++k) {
            tool_pairs_[k].resize(n_);
            for (std::size_t p = 0; p < n_; ++p)
                tool_pairs_[k][p] = make_contact_pair(material_, tools[k].material, s.radius[p], inf, s.mass[p], inf);
        }
    }
    bool relist = tool_geometry_.size() != tools.size() || chunk_listed_.size() != n_chunks_ ||
                  x_tool_build_.size() != n_;
    for (std::size_t k = 0; k < tools.size() && !relist; ++k)
        relist = !same_geometry(tool_geometry_[k], tools[k].geometry);
    for (Tool& tool : tools)
        if (tool.springs.size() != n_) {
            tool.springs.assign(n_, Vec3::Zero());
            tool.touching.assign(n_, 0);
            relist = true;
        }
    tool_partials_.resize(tools.size() * n_chunks_);
    if (relist) {  // candidate lists from scratch: every particle is tested at its chunk's first build
        tool_geometry_.clear();
        for (const Tool& tool : tools) tool_geometry_.push_back(tool.geometry);
        tool_chunks_.assign(tools.size() * n_chunks_, ToolChunk{});
        chunk_listed_.assign(n_chunks_, 0);
        x_tool_build_.assign(n_, Vec3::Zero());
        chunk_centre_.assign(n_chunks_, Vec3::Zero());
        chunk_radius_.assign(n_chunks_, 0.0);
    }
}

void ContactSet::chunk_moved(const ParticleState& s, std::size_t c) {
    if (!particles_ || list_->stale(s)) return;
    // stored only when it changes: thread 0 reads every chunk's flag in prepare()
    const std::uint8_t moved = list_->moved(s, c * kParticleChunk, std::min(n_, (c + 1) * kParticleChunk));
    set_if_changed(moved_[c].moved, moved);
}

void ContactSet::team_evaluate(const ParticleState& s, double dt, const TeamPart& part) {
    const auto& pairs = list_->pairs();
    const std::size_t np = pairs.size();
    const std::size_t n_pair_chunks = pair_partials_.size();
    // contiguous ranges at the team's cuts: the pairs are sorted by (i, j), so a thread mostly evaluates
    // the pairs of the particles it gathers and integrates itself (their results stay in its cache)
    for (std::size_t pc = part.begin(n_pair_chunks); pc < part.end(n_pair_chunks); ++pc) {
        Partial sum;
        const std::size_t k1 = std::min(np, (pc + 1) * kPairChunk);
        for (std::size_t k = pc * kPairChunk; k < k1; ++k) {
            const auto [i, j] = pairs[k];
            PairResult& r = results_[k];
            Vec3& spring = springs_next_[k];  // from springs_ (the step's start): evaluating again is harmless
            const Vec3 d = s.x[i] - s.x[j];
            const double dist = d.norm();
            const double overlap = s.radius[i] + s.radius[j] - dist;
            if (overlap <= 0 || dist <= 0) {
                spring.setZero();
                r.active = 0;
                continue;
            }
            spring = springs_[k];
            ContactInput in;
            in.overlap = overlap;
            in.normal = d / dist;
            const Vec3 arm_i = -(s.radius[i] - 0.5 * overlap) * in.normal;
            const Vec3 arm_j = (s.radius[j] - 0.5 * overlap) * in.normal;
            in.v_rel = (s.v[i] + s.w[i].cross(arm_i)) - (s.v[j] + s.w[j].cross(arm_j));
            in.w_rel = s.w[i] - s.w[j];
            in.dt = dt;
            const ContactOutput o = hertz_mindlin(pair_params_[k], in, spring);
            r.f_i = o.force_on_i;
            r.t_i = arm_i.cross(o.force_on_i) + o.rolling_torque_on_i;
            r.t_j = arm_j.cross(-o.force_on_i) - o.rolling_torque_on_i;
            r.roll_i = o.rolling_torque_on_i;
            r.energy = o.elastic_energy;
            r.damping = o.damping_power;
            r.friction = o.friction_power;
            r.active = 1;
            ++sum.active;
            sum.energy += r.energy;
            sum.damping += r.damping;
            sum.friction += r.friction;
        }
        set_if_changed(pair_partials_[pc], sum);  // thread 0 sums every chunk's partials
    }
}

bool ContactSet::team_pairs(const ParticleState& s, const BondSet& bonds, double dt, const TeamPart& part,
                            TeamBarrier& barrier) {
    const int tid = part.tid, nt = part.nt;
    if (!particles_) return true;
    if (stale_) {  // every thread took the same decision
        if (tid == 0) {
            const std::uint64_t t0 = team_ticks();
            try {
                rebuild(s, bonds);
            } catch (...) {
                rebuild_error_ = std::current_exception();
            }
            barrier.exclude(0, team_ticks() - t0);
        }
        barrier.wait(static_cast<unsigned>(nt), tid);
        if (rebuild_error_) return false;
    }
    team_evaluate(s, dt, part);
    // every pair result is in place before any particle gathers (no pairs: nothing to wait for)
    if (!list_->pairs().empty()) barrier.wait(static_cast<unsigned>(nt), tid);
    return true;
}

void ContactSet::chunk_loads(ParticleState& s, std::vector<Tool>& tools, std::size_t c, double t, double dt) {
    const std::size_t p0 = c * kParticleChunk, p1 = std::min(n_, p0 + kParticleChunk);
    if (particles_) {
        for (std::size_t p = p0; p < p1; ++p) {
            Vec3 f = Vec3::Zero(), tq = Vec3::Zero(), rr = Vec3::Zero();
            for (std::uint32_t e = adj_offset_[p]; e < adj_offset_[p + 1]; ++e) {
                const PairResult& r = results_[adj_entry_[e] >> 1];
                if (!r.active) continue;
                if (adj_entry_[e] & 1u) {
                    f -= r.f_i;
                    tq += r.t_j;
                    rr -= r.roll_i;
                } else {
                    f += r.f_i;
                    tq += r.t_i;
                    rr += r.roll_i;
                }
            }
            s.f[p] += f;
            s.t[p] += tq;
            rolling_[p] = rr;
        }
    } else {
        for (std::size_t p = p0; p < p1; ++p) rolling_[p].setZero();
    }
    if (tools.empty()) return;
    // Candidate lists: a particle not listed was farther than tool_margin_ from the tool's contact zone
    // at the build; it cannot reach the zone while its motion relative to the tool (in the tool's
    // local frame) stays below the margin. That motion is at most the particle's own displacement plus
    // the displacement of the tool's frame over the chunk's region: |N(x0) - x0| <= ||R - I|| |x0 - c|
    // + |N(c) - c| for the relative pose N since the build (R its rotation, c the chunk centre).
    bool relist = !chunk_listed_[c];
    if (!relist) {
        double d2 = 0;
        for (std::size_t p = p0; p < p1; ++p) d2 = std::max(d2, (s.x[p] - x_tool_build_[p]).squaredNorm());
        const double moved = std::sqrt(d2);
        const Vec3& centre = chunk_centre_[c];
        for (std::size_t k = 0; k < tools.size() && !relist; ++k) {
            const ToolChunk& tc = tool_chunks_[k * n_chunks_ + c];
            const Eigen::Matrix3d R = tools[k].rotation * tc.rotation.transpose();  // build pose -> current
            const Vec3 tr = tools[k].origin - R * tc.origin;
            const Vec3 back = R.transpose() * (centre - tr);  // the inverse relative pose applied to c
            const double frame = (R - Eigen::Matrix3d::Identity()).norm() * chunk_radius_[c] + (back - centre).norm();
            relist = !(moved + frame < 0.9 * tool_margin_);  // 10 % slack for round-off; NaN: rebuild
        }
    }
    if (relist) {
        // particles dropped from a list are outside the contact zone: no contact, no history (what
        // testing them every step would have left); listed ones are tested below
        for (std::size_t k = 0; k < tools.size(); ++k)
            for (std::size_t p = p0; p < p1; ++p)
                if (contact_zone_distance(tools[k], s.x[p], s.radius[p]) > 0) {
                    tools[k].springs[p].setZero();
                    tools[k].touching[p] = 0;
                }
        build_tool_lists(s, tools, c);
    }
    for (std::size_t k = 0; k < tools.size(); ++k) {
        Tool& tool = tools[k];  // written: springs[p], touching[p] of this chunk's particles only
        const Vec3 ref = tool.is_pendulum ? tool.pendulum.pivot : tool.origin;
        Partial sum;
        for (const std::uint32_t p : tool_chunks_[k * n_chunks_ + c].near) {
            Vec3 normal;
            double gap;
            if (!tool.closest(s.x[p], s.radius[p], normal, gap) || gap >= s.radius[p]) {
                tool.springs[p].setZero();
                tool.touching[p] = 0;
                continue;
            }
            ContactInput in;
            in.overlap = s.radius[p] - gap;
            in.normal = normal;
            const Vec3 arm = -(s.radius[p] - in.overlap) * normal;  // centre -> contact point on the tool surface
            const Vec3 cp = s.x[p] + arm;
            const Vec3 v_tool = tool.velocity_at(cp, t);
            in.v_rel = s.v[p] + s.w[p].cross(arm) - v_tool;
            in.w_rel = s.w[p] - (tool.is_pendulum ? Vec3(tool.omega * tool.pendulum.axis) : Vec3(Vec3::Zero()));
            in.dt = dt;
            const ContactOutput o = hertz_mindlin(tool_pairs_[k][p], in, tool.springs[p]);
            s.f[p] += o.force_on_i;
            s.t[p] += arm.cross(o.force_on_i) + o.rolling_torque_on_i;
            rolling_[p] += o.rolling_torque_on_i;
            sum.force -= o.force_on_i;
            sum.torque += (cp - ref).cross(-o.force_on_i) - o.rolling_torque_on_i;
            sum.power += o.force_on_i.dot(v_tool);  // power the tool delivers through this contact
            ++sum.active;
            sum.energy += o.elastic_energy;
            sum.damping += o.damping_power;
            sum.friction += o.friction_power;
            tool.touching[p] = 1;
        }
        set_if_changed(tool_partials_[k * n_chunks_ + c], sum);
    }
}

ContactStats ContactSet::finish(std::vector<Tool>& tools, double dt) {
    if (rebuild_error_) std::rethrow_exception(rebuild_error_);
    if (particles_) {
        // every listed pair was evaluated in this step (no pairs: nothing to swap, and no store)
        if (!springs_.empty() || !springs_next_.empty()) springs_.swap(springs_next_);
        set_if_changed(moved_valid_, true);  // every chunk checked after its integration (chunk_moved)
    }
    ContactStats st;
    if (particles_)
        for (const Partial& q : pair_partials_) {
            st.active += q.active;
            st.elastic_energy += q.energy;
            st.damping_power += q.damping;
            st.friction_power += q.friction;
        }
    for (std::size_t k = 0; k < tools.size(); ++k) {
        Vec3 F = Vec3::Zero(), T = Vec3::Zero();
        double P = 0;
        for (std::size_t c = 0; c < n_chunks_; ++c) {
            const Partial& q = tool_partials_[k * n_chunks_ + c];
            F += q.force;
            T += q.torque;
            P += q.power;
            st.tool_active += q.active;
            st.elastic_energy += q.energy;
            st.damping_power += q.damping;
            st.friction_power += q.friction;
        }
        tools[k].force = F;
        tools[k].torque = T;
        tools[k].work_on_particles += P * dt;
    }
    return st;
}

}  // namespace stalk
