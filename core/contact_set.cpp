#include "core/contact_set.h"

#include <algorithm>
#include <limits>
#include <stdexcept>

namespace stalk {

void ContactSet::setup(const ParticleState& s, const ContactMaterial& particle_material, double skin) {
    if (!(skin > 0)) throw std::invalid_argument("contact.skin must be > 0 (got " + std::to_string(skin) + ")");
    material_ = particle_material;
    list_ = std::make_unique<NeighbourList>(skin);
    force_rebuild_ = true;
    tool_pairs_.clear();
    (void)s;
}

void ContactSet::rebuild(const ParticleState& s, const BondSet& bonds) {
    const auto old_pairs = list_->pairs();
    const auto old_springs = springs_;
    list_->build(s, [&bonds](std::uint32_t i, std::uint32_t j) { return bonds.bonded(i, j); });
    const auto& pairs = list_->pairs();
    carry_over(old_pairs, old_springs, pairs, springs_, Vec3(Vec3::Zero()));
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

namespace {
/// Barrier of the team running the step (nothing for a lone thread).
inline void team_barrier(int nt) {
    if (nt > 1) {
#pragma omp barrier
    }
}
}  // namespace

void ContactSet::prepare(const ParticleState& s, std::vector<Tool>& tools, bool particles) {
    n_ = s.size();
    n_chunks_ = (n_ + kParticleChunk - 1) / kParticleChunk;
    particles_ = particles && list_ != nullptr;
    stale_ = particles_ && (force_rebuild_ || list_->stale(s));
    moved_.assign(n_chunks_, 0);
    rebuild_error_ = nullptr;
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
    for (Tool& tool : tools)
        if (tool.springs.size() != n_) {
            tool.springs.assign(n_, Vec3::Zero());
            tool.touching.assign(n_, 0);
        }
    tool_partials_.resize(tools.size() * n_chunks_);
}

bool ContactSet::team_pairs(const ParticleState& s, const BondSet& bonds, double dt, int tid, int nt) {
    if (!particles_) return true;
    const std::size_t ut = static_cast<std::size_t>(tid), unt = static_cast<std::size_t>(nt);
    bool rebuild_now = stale_;
    if (!rebuild_now) {  // needs_rebuild() split over the particle chunks
        for (std::size_t c = ut; c < n_chunks_; c += unt)
            moved_[c] = list_->moved(s, c * kParticleChunk, std::min(n_, (c + 1) * kParticleChunk));
        team_barrier(nt);
        for (std::size_t c = 0; c < n_chunks_ && !rebuild_now; ++c) rebuild_now = moved_[c] != 0;
    }
    if (rebuild_now) {  // every thread took the same decision
        if (tid == 0) {
            try {
                rebuild(s, bonds);
            } catch (...) {
                rebuild_error_ = std::current_exception();
            }
        }
        team_barrier(nt);
        if (rebuild_error_) return false;
    }
    const auto& pairs = list_->pairs();
    const std::size_t np = pairs.size();
    const std::size_t n_pair_chunks = pair_partials_.size();
    for (std::size_t pc = ut; pc < n_pair_chunks; pc += unt) {  // interleaved: contacts cluster in space
        Partial sum;
        const std::size_t k1 = std::min(np, (pc + 1) * kPairChunk);
        for (std::size_t k = pc * kPairChunk; k < k1; ++k) {
            const auto [i, j] = pairs[k];
            PairResult& r = results_[k];
            const Vec3 d = s.x[i] - s.x[j];
            const double dist = d.norm();
            const double overlap = s.radius[i] + s.radius[j] - dist;
            if (overlap <= 0 || dist <= 0) {
                springs_[k].setZero();
                r.active = 0;
                continue;
            }
            ContactInput in;
            in.overlap = overlap;
            in.normal = d / dist;
            const Vec3 arm_i = -(s.radius[i] - 0.5 * overlap) * in.normal;
            const Vec3 arm_j = (s.radius[j] - 0.5 * overlap) * in.normal;
            in.v_rel = (s.v[i] + s.w[i].cross(arm_i)) - (s.v[j] + s.w[j].cross(arm_j));
            in.w_rel = s.w[i] - s.w[j];
            in.dt = dt;
            const ContactOutput o = hertz_mindlin(pair_params_[k], in, springs_[k]);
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
        pair_partials_[pc] = sum;
    }
    team_barrier(nt);  // every pair result is in place before any particle gathers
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
    for (std::size_t k = 0; k < tools.size(); ++k) {
        Tool& tool = tools[k];  // written: springs[p], touching[p] of this chunk's particles only
        const Vec3 ref = tool.is_pendulum ? tool.pendulum.pivot : tool.origin;
        Partial sum;
        for (std::size_t p = p0; p < p1; ++p) {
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
        tool_partials_[k * n_chunks_ + c] = sum;
    }
}

ContactStats ContactSet::finish(std::vector<Tool>& tools, double dt) {
    if (rebuild_error_) std::rethrow_exception(rebuild_error_);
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
