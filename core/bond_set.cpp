#include "core/bond_set.h"

#include "core/bond_kernel.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#ifdef _OPENMP
#include <omp.h>
#endif

namespace stalk {

std::size_t BondSet::intact_count() const {
    return static_cast<std::size_t>(std::count(intact.begin(), intact.end(), std::uint8_t{1}));
}

namespace {
/// stress coefficient for a strength: 0 when the strength is <= 0 (the caller forces the ratio)
inline double per_strength(double coefficient, double strength) { return strength > 0 ? coefficient / strength : 0.0; }
}  // namespace

BondId BondSet::add(const ParticleState& s, std::uint32_t i, std::uint32_t j, const BondMaterial& mat,
                    const BondLimits& lim) {
    if (i == j || i >= s.size() || j >= s.size())
        throw std::invalid_argument("bond between particles " + std::to_string(i) + " and " + std::to_string(j) +
                                    " is not valid (need two distinct existing particles)");
    const double L0 = (s.x[j] - s.x[i]).norm();
    pi.push_back(i);
    pj.push_back(j);
    section.push_back(
        make_bond_section(mat, s.radius[i], s.radius[j], L0, s.mass[i], s.mass[j], s.inertia[i], s.inertia[j]));
    limits.push_back(lim);
    const Quat qb = initial_bond_frame(s.x[i], s.x[j]);
    ref_i.push_back(s.q[i].conjugate() * qb);
    ref_j.push_back(s.q[j].conjugate() * qb);
    intact.push_back(1);
    damage_.emplace_back();
    criterion = mat.tension_criterion;
    packed_dirty_ = true;
    pairs_dirty_ = true;
    return BondId{static_cast<std::uint32_t>(pi.size() - 1)};
}

std::size_t BondSet::break_nonpositive(double t) {
    std::size_t n = 0;
    for (std::size_t b = 0; b < size(); ++b) {
        const BondLimits& l = limits[b];
        if (intact[b] && (l.compressive <= 0 || l.tensile <= 0 || l.shear <= 0)) {
            intact[b] = 0;
            failed_loads_.erase(static_cast<std::uint32_t>(b));
            breaks.push_back(
                BreakEvent{t, static_cast<std::uint32_t>(b), pi[b], pj[b], Vec3::Zero(), BreakMode::Initial, INFINITY});
            ++n;
        }
    }
    if (n) {
        pairs_dirty_ = true;
        packed_dirty_ = true;
    }
    return n;
}

void BondSet::pack(std::size_t n) {
    const std::size_t nb = size();
    n_active_ = 0;
    for (std::size_t b = 0; b < nb; ++b) n_active_ += intact[b] ? 1 : 0;
    n_slots_ = (n_active_ + kBondBlock - 1) / kBondBlock * kBondBlock;
    slot_bond_.assign(n_slots_, 0);
    bond_slot_.assign(nb, -1);
    slot_i_.assign(n_slots_, 0);
    slot_j_.assign(n_slots_, 0);
    in_.assign(kBondInFields * n_slots_, 0.0);
    out_.assign(kBondOutFields * n_slots_, 0.0);
    rec_.assign(kBondRecord * n_slots_, 0.0);
    special_slots_.clear();
    damping_ = false;
    softening_ = false;
    damage_.resize(nb);
    const std::size_t ns = n_slots_;
    auto in = [&](BondInField f, std::size_t slot) -> double& { return in_[packed_index(slot, f, kBondInFields)]; };
    std::size_t slot = 0;
    for (std::size_t b = 0; b < nb; ++b) {
        if (!intact[b]) continue;
        slot_bond_[slot] = static_cast<std::uint32_t>(b);
        bond_slot_[b] = static_cast<std::int32_t>(slot);
        slot_i_[slot] = pi[b];
        slot_j_[slot] = pj[b];
        const Quat& ri = ref_i[b];
        const Quat& rj = ref_j[b];
        in(kInRiw, slot) = ri.w(), in(kInRix, slot) = ri.x(), in(kInRiy, slot) = ri.y(), in(kInRiz, slot) = ri.z();
        in(kInRjw, slot) = rj.w(), in(kInRjx, slot) = rj.x(), in(kInRjy, slot) = rj.y(), in(kInRjz, slot) = rj.z();
        const BondSection& sec = section[b];
        in(kInL0, slot) = sec.L0;
        in(kInKAxial, slot) = sec.k_axial;
        in(kInKTorsion, slot) = sec.k_torsion;
        in(kInKNear, slot) = sec.k_near;
        in(kInKFar, slot) = sec.k_far;
        in(kInCAxial, slot) = sec.c_axial;
        in(kInCShear, slot) = sec.c_shear;
        in(kInCRot, slot) = sec.c_rot;
        damping_ = damping_ || sec.c_axial > 0 || sec.c_rot > 0;
        softening_ = softening_ || sec.softening > 0;
        const BondLimits& lim = limits[b];
        const double inv_A = 1.0 / sec.A, rb_I = sec.rb / sec.I;
        in(kInCompN, slot) = per_strength(inv_A, lim.compressive);
        in(kInCompM, slot) = per_strength(rb_I, lim.compressive);
        in(kInTensN, slot) = per_strength(inv_A, lim.tensile);
        in(kInTensM, slot) = per_strength(rb_I, lim.tensile);
        in(kInShearT, slot) = per_strength(sec.rb / sec.J, lim.shear);
        in(kInShearV, slot) = per_strength((4.0 / 3.0) * inv_A, lim.shear);
        if (!(lim.compressive > 0 && lim.tensile > 0 && lim.shear > 0))
            special_slots_.push_back(static_cast<std::uint32_t>(slot));
        ++slot;
    }
    // padding: copies of the last bond with zero strength coefficients (never broken, never gathered)
    for (; slot < ns; ++slot) {
        const std::size_t last = n_active_ - 1;
        slot_bond_[slot] = slot_bond_[last];
        slot_i_[slot] = slot_i_[last];
        slot_j_[slot] = slot_j_[last];
        for (std::size_t f = 0; f < kBondInFields; ++f)
            in_[packed_index(slot, f, kBondInFields)] = in_[packed_index(last, f, kBondInFields)];
        for (BondInField f : {kInCompN, kInCompM, kInTensN, kInTensM, kInShearT, kInShearV}) in(f, slot) = 0.0;
    }
    // CSR over the active slots: for each particle the record halves of the bonds where it is i, then
    // of those where it is j, each in slot (= bond) order
    adj_offset_.assign(n + 1, 0);
    std::vector<std::uint32_t> n_as_i(n, 0);
    for (std::size_t k = 0; k < n_active_; ++k) {
        ++n_as_i[slot_i_[k]];
        ++adj_offset_[slot_i_[k] + 1];
        ++adj_offset_[slot_j_[k] + 1];
    }
    for (std::size_t p = 0; p < n; ++p) adj_offset_[p + 1] += adj_offset_[p];
    adj_slot_.assign(adj_offset_[n], 0);
    std::vector<std::uint32_t> fill_i(adj_offset_.begin(), adj_offset_.end() - 1), fill_j(n);
    for (std::size_t p = 0; p < n; ++p) fill_j[p] = adj_offset_[p] + n_as_i[p];
    for (std::size_t k = 0; k < n_active_; ++k) {
        const auto base = static_cast<std::uint32_t>(k * kBondRecord);
        adj_slot_[fill_i[slot_i_[k]]++] = base + static_cast<std::uint32_t>(kRecSideI);
        adj_slot_[fill_j[slot_j_[k]]++] = base + static_cast<std::uint32_t>(kRecSideJ);
    }
    // the order of the fused gather (team_apply): by last block, counting sort
    const std::size_t n_blocks = n_slots_ / kBondBlock;
    std::vector<std::uint32_t>& last_block = last_block_;
    last_block.assign(n, 0);
    first_block_.assign(n, 0);
    ready_.assign(n_blocks + 2, 0);
    for (std::size_t p = 0; p < n; ++p) {
        if (adj_offset_[p] == adj_offset_[p + 1]) continue;
        std::uint32_t lo = UINT32_MAX, hi = 0;
        for (std::uint32_t e = adj_offset_[p]; e < adj_offset_[p + 1]; ++e) {
            const auto blk = static_cast<std::uint32_t>(adj_slot_[e] / kBondRecord / kBondBlock);
            lo = std::min(lo, blk), hi = std::max(hi, blk);
        }
        first_block_[p] = lo, last_block[p] = hi;
        ++ready_[hi + 2];
    }
    for (std::size_t b = 2; b < ready_.size(); ++b) ready_[b] += ready_[b - 1];
    gather_order_.assign(ready_.back(), 0);
    for (std::size_t p = 0; p < n; ++p)
        if (adj_offset_[p] != adj_offset_[p + 1]) gather_order_[ready_[last_block[p] + 1]++] = static_cast<std::uint32_t>(p);
    ready_.pop_back();  // now ready_[b] = particles whose last block is < b, b = 0 .. n_blocks
    // block_cut_[q]: the first block with records of a particle >= q (non-decreasing in q; n_blocks at q = n)
    block_cut_.assign(n + 1, static_cast<std::uint32_t>(n_blocks));
    block_cut_[0] = 0;
    for (std::size_t q = n; q-- > 1;)
        block_cut_[q] = adj_offset_[q] != adj_offset_[q + 1] ? std::min(block_cut_[q + 1], first_block_[q])
                                                             : block_cut_[q + 1];
    packed_intact_ = intact;
    packed_particles_ = n;
    packed_bonds_ = nb;
    packed_dirty_ = false;
}

std::size_t BondSet::apply(ParticleState& s, double t) {
    int nt = 1;
#ifdef _OPENMP
    if (!omp_in_parallel()) nt = omp_get_max_threads();
#endif
    begin_apply(s, nt);
    TeamBarrier barrier;
#ifdef _OPENMP
    if (nt > 1 && n_active_ > 0) {
#pragma omp parallel num_threads(nt)
    {
        const TeamPart part{omp_get_thread_num(), omp_get_num_threads(), nullptr};
        (void)team_apply(s, part, barrier, part.begin(s.size()), part.end(s.size()));
    }
    } else
#endif
    {
        // one thread: no parallel region at all (entering one costs microseconds even for a team of one)
        (void)team_apply(s, TeamPart{}, barrier, 0, s.size());
    }
    return end_apply(s, t);
}

void BondSet::begin_apply(const ParticleState& s, int team_size) {
    static_assert(sizeof(Vec3) == 3 * sizeof(double) && sizeof(Quat) == 4 * sizeof(double),
                  "the bond kernel reads Eigen vectors and quaternions as flat arrays");
    const std::size_t n = s.size();
    if (packed_dirty_ || packed_particles_ != n || packed_bonds_ != size() || packed_intact_ != intact) pack(n);
    set_if_changed(last_broken_energy_, 0.0);
    // (written only where it changes: the other threads of a team read these during the step, and a
    // write by thread 0 would cost each of them a cache-line transfer every step)
    const std::size_t team = static_cast<std::size_t>(std::max(1, team_size));
    if (team_broken_.size() != team) team_broken_.assign(team, TeamCount{});
    for (TeamCount& c : team_broken_) set_if_changed(c.broken, std::size_t{0});
    set_if_changed(softened_broken_, std::size_t{0});
    BondKernelArgs& a = args_;
    // the kernel reads the particle state through these (team_apply must be given the same state)
    // and writes only the packed outputs and records
    set_if_changed(a.x, static_cast<const double*>(s.x.data()->data()));
    set_if_changed(a.q, static_cast<const double*>(s.q.data()->coeffs().data()));
    set_if_changed(a.v, static_cast<const double*>(s.v.data()->data()));
    set_if_changed(a.w, static_cast<const double*>(s.w.data()->data()));
    set_if_changed(a.pi, static_cast<const std::uint64_t*>(slot_i_.data()));
    set_if_changed(a.pj, static_cast<const std::uint64_t*>(slot_j_.data()));
    set_if_changed(a.in, static_cast<const double*>(in_.data()));
    set_if_changed(a.out, out_.data());
    set_if_changed(a.rec, rec_.data());
    set_if_changed(a.damping, damping_);
    set_if_changed(a.outer_fibre, criterion == TensionCriterion::OuterFibre);
}

bool BondSet::team_apply(ParticleState& s, const TeamPart& part, TeamBarrier& barrier, std::size_t p_begin,
                         std::size_t p_end, const std::function<void()>& before_barrier) {
    if (n_active_ == 0) {
        if (before_barrier) before_barrier();
        return false;
    }
    const unsigned nt = static_cast<unsigned>(part.nt);
    const std::size_t n_blocks = n_slots_ / kBondBlock;
    double* f = s.f.data()->data();
    double* t = s.t.data()->data();
    if (!softening_) {
        // the blocks cut where the particles are: a thread evaluates the bonds of the particles it
        // gathers and integrates (bonds in particle order), so few records cross to another thread
        const std::size_t b0 = block_cut_[p_begin], b1 = block_cut_[p_end];
        // 1. evaluate this thread's blocks (independent of every other block) a tile at a time, and
        // after each tile gather the particles of [p_begin, p_end) whose records all lie in this
        // thread's blocks evaluated so far, while those records are in cache; 2. after the barrier,
        // the particles of [p_begin, p_end) with records from other threads' blocks
        constexpr std::size_t kTile = 16;  // blocks: 128 bonds, 16 KiB of records
        std::size_t broken = 0, g = ready_[b0];
        for (std::size_t tb = b0; tb < b1; tb += kTile) {
            const std::size_t te = std::min(b1, tb + kTile);
            broken += evaluate_bond_blocks(args_, tb, te);
            gather_bond_records_listed(rec_.data(), adj_offset_.data(), adj_slot_.data(), gather_order_.data() + g,
                                       ready_[te] - g, first_block_.data(), b0, p_begin, p_end, f, t);
            g = ready_[te];
        }
        // (begin_apply left it 0; a store of the same 0 would still move the line to this core)
        if (broken != 0) team_broken_[static_cast<std::size_t>(part.tid)].broken = broken;
        if (before_barrier) before_barrier();
        barrier.wait(nt, part.tid);
        if (b0 > 0 || b1 < n_blocks)  // (a lone thread has gathered every particle in its tiles)
            gather_bond_records_rest(rec_.data(), adj_offset_.data(), adj_slot_.data(), first_block_.data(),
                                     last_block_.data(), b0, b1, p_begin, p_end, f, t);
        return true;
    }
    const std::size_t b0 = part.begin(n_blocks), b1 = part.end(n_blocks);
    // with softening: every block's outputs first, then the damage pass (serial, bond order), then the
    // gather per particle in CSR order (deterministic whatever the thread count)
    if (const std::size_t broken = evaluate_bond_blocks(args_, b0, b1); broken != 0)
        team_broken_[static_cast<std::size_t>(part.tid)].broken = broken;
    if (before_barrier) before_barrier();
    barrier.wait(nt, part.tid);
    if (part.tid == 0) {
        const std::uint64_t t0 = team_ticks();
        softened_broken_ = soften();
        barrier.exclude(0, team_ticks() - t0);
    }
    barrier.wait(nt, part.tid);
    gather_bond_records(rec_.data(), adj_offset_.data(), adj_slot_.data(), p_begin, p_end, f, t);
    return true;
}

bool BondSet::failures_pending() const {
    if (n_active_ == 0) return false;
    if (softening_ || !special_slots_.empty()) return true;
    for (const TeamCount& c : team_broken_)
        if (c.broken > 0) return true;
    return false;
}

std::size_t BondSet::end_apply(const ParticleState& s, double t) {
    if (n_active_ == 0) return 0;
    const double* out = out_.data();
    double* out_w = out_.data();
    auto O = [](std::size_t k, BondOutField f) { return packed_index(k, f, kBondOutFields); };
    std::size_t newly_broken = 0;
    if (softening_) {
        newly_broken = softened_broken_;
    } else {
        for (const TeamCount& c : team_broken_) newly_broken += c.broken;
    }
    // 3. strengths <= 0: broken at the first check (ratio INFINITY, first infinite criterion)
    for (std::uint32_t k : special_slots_) {
        const BondLimits& lim = limits[slot_bond_[k]];
        if (!(out_w[O(k, kOutRatio)] >= 1.0)) ++newly_broken;
        out_w[O(k, kOutRatio)] = INFINITY;
        out_w[O(k, kOutMode)] = static_cast<double>(!(lim.compressive > 0) ? BreakMode::Compression
                                                    : !(lim.tensile > 0)   ? BreakMode::Tension
                                                                           : BreakMode::Shear);
    }
    // 4. record failures serially, in bond order
    if (newly_broken) {
        for (std::size_t k = 0; k < n_active_; ++k) {
            if (out[O(k, kOutMode)] == 0.0) continue;
            const std::uint32_t b = slot_bond_[k];
            intact[b] = 0;
            last_broken_energy_ += out[O(k, kOutEnergy)];
            failed_loads_[b] = slot_loads(k);
            breaks.push_back(BreakEvent{t, b, pi[b], pj[b], 0.5 * (s.x[pi[b]] + s.x[pj[b]]),
                                        static_cast<BreakMode>(static_cast<int>(out[O(k, kOutMode)])),
                                        out[O(k, kOutRatio)]});
        }
        pairs_dirty_ = true;
        packed_dirty_ = true;
    }
    return newly_broken;
}

std::size_t BondSet::soften() {
    auto O = [this](std::size_t k, BondOutField f) -> double& { return out_[packed_index(k, f, kBondOutFields)]; };
    std::size_t broken = 0;
    for (std::size_t k = 0; k < n_active_; ++k) {
        const std::uint32_t b = slot_bond_[k];
        const double r = O(k, kOutRatio);
        const double soft = section[b].softening;
        const BondLimits& lim = limits[b];
        const bool special = !(lim.compressive > 0 && lim.tensile > 0 && lim.shear > 0);
        BondDamage& h = damage_[b];
        if (!(soft > 0) || special) {  // brittle (or fixed up after the gather): the kernel's verdict
            broken += r >= 1.0 ? 1 : 0;
            continue;
        }
        if (!(r >= 1.0) && !(h.kappa > 1.0)) continue;  // intact, undamaged
        // the same steps as soften_bond_loads(), on the packed outputs and records
        if (r >= 1.0 && h.first_mode == BreakMode::None) h.first_mode = static_cast<BreakMode>(static_cast<int>(O(k, kOutMode)));
        const double f_old = softening_factor(h.kappa, soft);
        h.kappa = std::max(h.kappa, r);
        const double f = softening_factor(h.kappa, soft);
        const double u0 = O(k, kOutEnergy);
        last_broken_energy_ += (f_old - f) * u0;  // released at constant deformation
        double* rec = rec_.data() + k * kBondRecord;
        for (std::size_t c = 0; c < kBondRecord; ++c) rec[c] *= f;
        for (BondOutField fld : {kOutEnergy, kOutDamping, kOutAxial, kOutShear, kOutTorsion}) O(k, fld) *= f;
        O(k, kOutBend2i) *= f * f;
        O(k, kOutBend2j) *= f * f;
        const bool br = h.kappa >= 1.0 + soft;
        O(k, kOutRatio) = br ? h.kappa : f * r;
        O(k, kOutMode) = br ? static_cast<double>(h.first_mode) : 0.0;
        broken += br ? 1 : 0;
    }
    return broken;
}

double BondSet::damage(std::size_t b) const {
    if (b >= size()) throw std::out_of_range("bond index " + std::to_string(b) + " out of range");
    if (b >= damage_.size()) return 0.0;
    return 1.0 - softening_factor(damage_[b].kappa, section[b].softening);
}

BondLoads BondSet::slot_loads(std::size_t k) const {
    auto o = [&](BondOutField f) { return out_[packed_index(k, f, kBondOutFields)]; };
    BondLoads L;
    const double* r = rec_.data() + k * kBondRecord;
    const double* ri = r + kRecSideI;
    const double* rj = r + kRecSideJ;
    L.force_on_j = Vec3(rj[kRecForce], rj[kRecForce + 1], rj[kRecForce + 2]);
    L.moment_on_i = Vec3(ri[kRecMoment], ri[kRecMoment + 1], ri[kRecMoment + 2]);
    L.moment_on_j = Vec3(rj[kRecMoment], rj[kRecMoment + 1], rj[kRecMoment + 2]);
    L.axial = o(kOutAxial);
    L.shear = o(kOutShear);
    L.torsion = o(kOutTorsion);
    L.bending_i = std::sqrt(o(kOutBend2i));
    L.bending_j = std::sqrt(o(kOutBend2j));
    L.strain_energy = o(kOutEnergy);
    L.damping_power = o(kOutDamping);
    L.stress_ratio = o(kOutRatio);
    L.mode = static_cast<BreakMode>(static_cast<int>(o(kOutMode)));
    return L;
}

BondLoads BondSet::loads_of(std::size_t b) const {
    if (b >= size()) throw std::out_of_range("bond index " + std::to_string(b) + " out of range");
    if (!intact[b]) {
        const auto it = failed_loads_.find(static_cast<std::uint32_t>(b));
        return it == failed_loads_.end() ? BondLoads{} : it->second;
    }
    if (b >= bond_slot_.size() || bond_slot_[b] < 0) return BondLoads{};
    return slot_loads(static_cast<std::size_t>(bond_slot_[b]));
}

double BondSet::stress_ratio(std::size_t b) const {
    if (b < bond_slot_.size() && intact[b] && bond_slot_[b] >= 0)
        return out_[packed_index(static_cast<std::size_t>(bond_slot_[b]), kOutRatio, kBondOutFields)];
    return loads_of(b).stress_ratio;
}

double BondSet::strain_energy() const {
    double e = 0;
    for (std::size_t k = 0; k < n_active_; ++k)
        if (intact[slot_bond_[k]]) e += out_[packed_index(k, kOutEnergy, kBondOutFields)];
    return e;
}

double BondSet::damping_power() const {
    double p = 0;
    for (std::size_t k = 0; k < n_active_; ++k)
        if (intact[slot_bond_[k]]) p += out_[packed_index(k, kOutDamping, kBondOutFields)];
    return p;
}

bool BondSet::bonded(std::uint32_t i, std::uint32_t j) const {
    if (pairs_dirty_) {
        sorted_pairs_.clear();
        for (std::size_t b = 0; b < size(); ++b)
            if (intact[b]) sorted_pairs_.emplace_back(std::min(pi[b], pj[b]), std::max(pi[b], pj[b]));
        std::sort(sorted_pairs_.begin(), sorted_pairs_.end());
        pairs_dirty_ = false;
    }
    const std::pair<std::uint32_t, std::uint32_t> key{std::min(i, j), std::max(i, j)};
    return std::binary_search(sorted_pairs_.begin(), sorted_pairs_.end(), key);
}

std::vector<double> BondSet::particle_damage(std::size_t n) const {
    std::vector<double> total(n, 0.0), broken(n, 0.0);
    for (std::size_t b = 0; b < size(); ++b) {
        total[pi[b]] += 1;
        total[pj[b]] += 1;
        if (!intact[b]) {
            broken[pi[b]] += 1;
            broken[pj[b]] += 1;
        }
    }
    for (std::size_t p = 0; p < n; ++p) broken[p] = total[p] > 0 ? broken[p] / total[p] : 0.0;
    return broken;
}

}  // namespace stalk
