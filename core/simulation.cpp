#include "core/simulation.h"

#include "core/critical_step.h"
#include "core/particle_kernel.h"
#include "core/validation.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <sstream>
#ifdef _OPENMP
#include <omp.h>
#endif

namespace stalk {

void validate(const SimulationOptions& o) {
    require_at_least("simulation.time_step", o.time_step, 0.0);
    if (!(o.time_step_fraction > 0 && o.time_step_fraction <= 1))
        fail_field("simulation.time_step_fraction", "in (0, 1]", o.time_step_fraction);
    if (!(o.local_damping >= 0 && o.local_damping < 1)) fail_field("simulation.local_damping", "in [0, 1)", o.local_damping);
    require_at_least("simulation.viscous_damping", o.viscous_damping, 0.0);
    require_at_least("simulation.neighbour_skin", o.neighbour_skin, 0.0);
    require_positive("simulation.runaway_factor", o.runaway_factor);
    if (o.check_interval < 1) fail_field("simulation.check_interval", ">= 1", o.check_interval);
    for (int k = 0; k < 3; ++k) require_finite("simulation.gravity", o.gravity[k]);
    validate(o.particle_material, "simulation.particle_material");
}

namespace {
void validate_particles(const ParticleState& s) {
    for (std::size_t p = 0; p < s.size(); ++p) {
        const std::string f = "particles[" + std::to_string(p) + "]";
        require_positive(f + ".radius", s.radius[p]);
        require_positive(f + ".mass", s.mass[p]);
        require_positive(f + ".inertia", s.inertia[p]);
        for (int k = 0; k < 3; ++k) require_finite(f + ".position", s.x[p][k]);
    }
}

/// Exact rotation quaternion exp(w dt / 2) (series for small angles, trigonometry otherwise).
inline Quat rotation_increment(const Vec3& w, double dt) {
    const double h2 = 0.25 * w.squaredNorm() * dt * dt;  // (|w| dt / 2)^2
    double c, s_over;                                      // cos(h), sin(h)/h * dt/2
    if (h2 < 1e-4) {
        c = 1.0 - h2 * (0.5 - h2 / 24.0);
        s_over = 0.5 * dt * (1.0 - h2 * (1.0 / 6.0 - h2 / 120.0));
    } else {
        const double h = std::sqrt(h2);
        c = std::cos(h);
        s_over = 0.5 * dt * std::sin(h) / h;
    }
    return Quat(c, s_over * w.x(), s_over * w.y(), s_over * w.z());
}
}  // namespace

TimeStepEstimate Simulation::estimate_time_step() const {
    TimeStepEstimate est;
    const std::size_t n = state.size();
    std::vector<double> lam_t(n, 0.0), lam_r(n, 0.0), d_t(n, 0.0), d_r(n, 0.0);
    for (std::size_t b = 0; b < bonds.size(); ++b) {
        if (!bonds.intact[b]) continue;
        const BondSection& s = bonds.section[b];
        const double c = 0.5 * s.k_shear * s.L0;  // 6EI/(L^2(1+phi)): shear-rotation coupling
        for (std::uint32_t p : {bonds.pi[b], bonds.pj[b]}) {
            const double m = state.mass[p], I = state.inertia[p];
            const double cross = 2.0 * c / std::sqrt(m * I);
            // Gershgorin row sums of the mass-scaled stiffness M^-1/2 K M^-1/2 (neighbour taken with the same mass)
            lam_t[p] += std::max(2.0 * s.k_axial / m, 2.0 * s.k_shear / m + cross);
            lam_r[p] += std::max(2.0 * s.k_torsion / I, (s.k_near + std::abs(s.k_far)) / I + cross);
            // the same bound on the mass-scaled viscous damping matrix (bond damping_ratio > 0): the shear
            // damper acts on vj - vi - ((wi + wj)/2) x d, so it couples to both rotations with arm L0/2
            const double dcross = s.c_shear * s.L0 / std::sqrt(m * I);
            d_t[p] += 2.0 * std::max(s.c_axial, s.c_shear) / m + dcross;
            d_r[p] += (2.0 * s.c_rot + 0.5 * s.c_shear * s.L0 * s.L0) / I + dcross;
        }
    }
    // Leapfrog with a viscous force c v on a mode of frequency w = sqrt(lam) and damping rate d = c/m is
    // stable for lam dt^2 + 2 d dt < 4, i.e. dt < (sqrt(d^2 + 4 lam) - d) / lam (= 2/w (sqrt(1 + zeta^2) - zeta),
    // zeta = d / (2 w)); undamped: 2/w. Both bounds grow with lam and d, so the per-particle bounds keep it safe.
    auto limit = [](double lam, double d) {
        return lam > 0 ? (std::sqrt(d * d + 4.0 * lam) - d) / lam : double(INFINITY);
    };
    // The options' damping of the particles: Cundall local damping -alpha |F| sign(v_old) acts on the
    // highest mode, whose velocity before the step has the sign of its displacement, along F and makes the
    // loads (1 + alpha) F (critical_step.h; measured on the default specimen without bond damping at alpha
    // 0.7: stable at 2.5 us, blown up at 2.9 us, where the bound without alpha was 3.08 us); mass-
    // proportional viscous damping eta adds eta to every mode's damping rate. Per mode:
    // (1 + alpha)(lam dt^2 + 2 d dt) + 2 eta dt <= 4.
    const double g = 1.0 + options.local_damping, eta = options.viscous_damping;
    bool damped = false;
    double undamped = INFINITY;
    for (std::size_t p = 0; p < n; ++p) {
        est.bonds = std::min({est.bonds, limit(g * lam_t[p], g * d_t[p] + eta), limit(g * lam_r[p], g * d_r[p] + eta)});
        undamped = std::min({undamped, limit(g * lam_t[p], eta), limit(g * lam_r[p], eta)});
        damped = damped || d_t[p] > 0 || d_r[p] > 0;
    }
    est.bonds_bound = est.bonds;
    if (damped) {
        // The per-particle bound adds each particle's largest stiffness and largest damping as if they were
        // one motion: with the shear and rotational dashpots several times too small a step (8.8x below
        // undamped for the cutting specimen at damping 0.7, where one mode at zeta 0.7 loses 1.9x). The
        // limit of the linearised network itself (critical_step.h), with the viscous and the local (Cundall)
        // damping of the options, less a margin for the Lanczos estimate's approach from above
        // (kDampedStepMargin), and never above the bound without bond dashpots (the per-particle one, with
        // the options' damping): a damped run takes at most the undamped run's step.
        // (the Lanczos step is at or above the true limit: it is not raised to the per-particle bound, which
        // is rigorous only for equal m / I)
        const DampedStepEstimate d =
            damped_bond_critical_step(state, bonds, options.viscous_damping, options.local_damping);
        est.damped_iterations = d.iterations;
        if (std::isfinite(d.dt) && d.dt > 0) est.bonds = std::min(undamped, d.dt / (1.0 + kDampedStepMargin));
    }
    if (any_contacts()) {
        const ContactMaterial& m = options.particle_material;
        const double G = m.youngs_modulus / (2.0 * (1.0 + m.poisson));
        for (std::size_t p = 0; p < n; ++p) {
            const double rho = state.mass[p] / (4.0 / 3.0 * M_PI * std::pow(state.radius[p], 3));
            est.contacts = std::min(est.contacts, rayleigh_time_step(state.radius[p], rho, G, m.poisson));
        }
    }
    return est;
}

void Simulation::set_time_step_unchecked(double dt) {
    if (!(dt > 0) || !std::isfinite(dt))
        throw std::invalid_argument("Simulation::set_time_step_unchecked: dt must be > 0 and finite (got " +
                                    format_value(dt) + ")");
    dt_ = dt;
}

void Simulation::initialize() {
    validate(options);
    validate_particles(state);
    for (const Tool& t : tools) validate(t);
    initially_broken_ = bonds.break_nonpositive(0.0);
    const TimeStepEstimate est = estimate_time_step();
    const double crit = est.critical();
    if (options.time_step > 0) {
        if (std::isfinite(crit) && options.time_step > crit)
            throw std::invalid_argument("simulation.time_step must be <= the critical step " + format_value(crit) +
                                        " s (got " + format_value(options.time_step) + ")");
        dt_ = options.time_step;
    } else {
        if (!std::isfinite(crit))
            throw std::invalid_argument("simulation.time_step must be set > 0 when there are no bonds or contacts (got 0)");
        dt_ = options.time_step_fraction * crit;
    }
    double min_r = INFINITY;
    for (double r : state.radius) min_r = std::min(min_r, r);
    if (any_contacts())
        contacts_.setup(state, options.particle_material, options.neighbour_skin > 0 ? options.neighbour_skin : 0.2 * min_r);
    // initial stored energy (bonds may be created pre-strained, e.g. an initial mode shape)
    energy_ = EnergyAccount{};
    double u0 = 0, k0 = 0;
    for (std::size_t b = 0; b < bonds.size(); ++b) {
        if (!bonds.intact[b]) continue;
        const std::uint32_t i = bonds.pi[b], j = bonds.pj[b];
        const BondKinematics k{state.x[i], state.x[j], state.q[i], state.q[j], state.v[i], state.v[j],
                               state.w[i], state.w[j], bonds.ref_i[b], bonds.ref_j[b]};
        u0 += timoshenko_bond_loads(k, bonds.section[b], bonds.limits[b], bonds.criterion).strain_energy;
    }
    for (std::size_t p = 0; p < state.size(); ++p)
        k0 += 0.5 * state.mass[p] * state.v[p].squaredNorm() + 0.5 * state.inertia[p] * state.w[p].squaredNorm();
    energy_.initial = u0 + k0;
    energy_.bond_strain = u0;
    energy_.kinetic = k0;
    x0_.assign(state.x.begin(), state.x.end());
    for (Tool& t : tools) {
        t.initial_com = t.pendulum.centre_of_mass;
        t.omega = t.is_pendulum ? t.pendulum.omega0 : 0.0;
        // a compliant tool arrives at the programme speed (the machine runs before the first contact)
        if (t.compliance > 0) t.body_velocity = t.programme_velocity(0.0).dot(t.spring_axis);
    }
    forces_zero_ = false;
    has_bond_damping_ = false;
    for (const BondSection& s : bonds.section) has_bond_damping_ = has_bond_damping_ || s.c_axial > 0 || s.c_rot > 0;
    initialized_ = true;
}

int Simulation::planned_team() const {
#ifdef _OPENMP
    if (!omp_in_parallel()) return omp_get_max_threads();
#endif
    return 1;
}

void Simulation::step() { run(1); }

void Simulation::step_serial() {
    // one thread: no parallel region (entering one costs more than a microsecond even for a team of one)
    step_begin(1);
    std::exception_ptr error;
    step_phases(0, 1, error);
    if (error) std::rethrow_exception(error);
    step_end();
}

std::size_t Simulation::run(std::size_t max_steps, const std::function<bool()>& after_step) {
    if (!initialized_) throw std::logic_error("Simulation::step() / run() called before initialize()");
    const int team = planned_team();
    std::size_t done = 0;
    scan_external_loads();
    contacts_.forget_moved();  // the caller may have moved particles since the last step
    if (team <= 1) {
        while (done < max_steps) {
            step_serial();
            ++done;
            if (after_step && !after_step()) break;
        }
        return done;
    }
#ifdef _OPENMP
    // One parallel region for all the steps: thread 0 runs the serial parts (the end of a step,
    // after_step, the start of the next) while the others wait at a spin barrier (one crossing:
    // TeamBarrier::serial). Entering a region costs about 3 us on the development machine, an OpenMP
    // barrier 1.4 us, against 30 us for a step of the 828-sphere tube on one core: the phases are
    // separated by spin barriers. The arithmetic and its order are those of one thread, so the results
    // are bitwise the same.
    std::exception_ptr error;
    bool more = false, stop = false, stepped = false;
#pragma omp parallel num_threads(team)
    {
        const int tid = omp_get_thread_num(), nt = omp_get_num_threads();
        const unsigned unt = static_cast<unsigned>(nt);
        // thread 0, while the others wait: the end of a step, after_step, the start of the next
        auto between_steps = [&]() {
            if (stepped && !error) {
                try {
                    balance_team(nt);
                    step_end();
                    ++done;
                    if (after_step && !after_step()) stop = true;
                } catch (...) {
                    error = std::current_exception();
                }
            }
            more = !error && !stop && done < max_steps;
            if (more) {
                try {
                    step_begin(nt);
                } catch (...) {
                    error = std::current_exception();
                    more = false;
                }
            }
            stepped = more;
        };
        while (true) {
            barrier_.serial(unt, tid, between_steps);
            if (!more) break;  // `more` is written again only after this step's phases
            step_phases(tid, nt, error);
        }
    }
    if (error) std::rethrow_exception(error);
#endif
    return done;
}

void Simulation::scan_external_loads() {
    const std::size_t n = state.size(), n_chunks = (n + kParticleChunk - 1) / kParticleChunk;
    chunk_external_.assign(n_chunks, 0);
    for (std::size_t c = 0; c < n_chunks; ++c) {
        const std::size_t p0 = c * kParticleChunk, m = std::min(n, p0 + kParticleChunk) - p0;
        chunk_external_[c] =
            any_nonzero(state.f_external[p0].data(), 3 * m) || any_nonzero(state.t_external[p0].data(), 3 * m);
    }
}

void Simulation::step_begin(int team) {
    const std::size_t n = state.size();
    if (!forces_zero_ || state.f.size() != n) {  // the first step (later steps find them zeroed)
        for (std::size_t p = 0; p < n; ++p) {
            state.f[p].setZero();
            state.t[p].setZero();
        }
    }
    forces_zero_ = false;
    integrate_sums_.resize(kSums * ((n + kParticleChunk - 1) / kParticleChunk));
    if (any_contacts()) contacts_.prepare(state, tools, options.contacts);
    bonds.begin_apply(state, team);
}

void Simulation::step_phases(int tid, int nt, std::exception_ptr& error) {
    // the contact pairs and the bonds (evaluate, barrier, gather of the thread's own particles); the
    // serial part by thread 0 and a barrier only when bonds broke (or soften, or there are no bonds);
    // then contacts, integration, the neighbour-list check and zeroing per chunk (step_team)
    const std::uint64_t t0 = nt > 1 ? team_ticks() : 0;
    if (nt > 1) (void)barrier_.take_waited(tid);  // run()'s waits between steps are nobody's work
    const bool cuts = nt > 1 && team_bounds_.size() == static_cast<std::size_t>(nt) + 1;
    const TeamPart part{tid, nt, cuts ? team_bounds_.data() : nullptr};  // no cuts yet: equal parts
    // each thread gathers the bond loads of the particles it integrates (the chunks of its part)
    const std::size_t n = state.size(), n_chunks = (n + kParticleChunk - 1) / kParticleChunk;
    const std::size_t q0 = std::min(n, part.begin(n_chunks) * kParticleChunk);
    const std::size_t q1 = std::min(n, part.end(n_chunks) * kParticleChunk);
    // the listed contact pairs beside the bonds, after the thread's kernel blocks (their results are
    // still in cache when its particles gather them), when no neighbour-list rebuild is due: they read
    // positions and velocities only; else after the bonds' failures (step_team)
    const bool met = bonds.team_apply(state, part, barrier_, q0, q1, [&] {
        if (any_contacts() && contacts_.pairs_early()) contacts_.team_evaluate(state, dt_, part);
    });
    // Quiet step (the usual one): the team met after the bond kernel (and the early contact pairs) and
    // no bond broke. Then end_apply only adds up, touching nothing the others read (no invalidate():
    // the contact pairs stand), and every particle's bond loads are complete once its own thread has
    // gathered them: no barrier. Every thread reads the same answer after that barrier.
    const bool quiet = met && !bonds.failures_pending();
    if (tid == 0) {
        // Failures recorded (the neighbour list is rebuilt in this step if any bond broke), the energy
        // they and the bond damping take. No particle load is touched: the other threads may still
        // be gathering.
        try {
            const std::size_t newly_broken = bonds.end_apply(state, time_);
            if (newly_broken > 0) contacts_.invalidate();
            // softening damage dissipates without breaking: added every step when any bond softens
            if (newly_broken > 0 || bonds.softening_active()) energy_.broken_bonds += bonds.last_broken_energy();
            if (has_bond_damping_) energy_.bond_damping += bonds.damping_power() * dt_;
        } catch (...) {
            error = std::current_exception();
        }
    }
    if (!quiet) barrier_.wait(static_cast<unsigned>(nt), tid);
    // in a quiet step `error` is not read here (thread 0 may be writing it); a failure of end_apply
    // there is rethrown after the step, whose particle loops every thread runs
    if (quiet || !error) step_team(part);
    if (nt > 1 && static_cast<std::size_t>(tid) < team_work_.size()) {
        // this step's work of the thread: its time in the phases less its waits at the barriers
        const std::uint64_t total = team_ticks() - t0, waited = barrier_.take_waited(tid);
        team_work_[static_cast<std::size_t>(tid)].ticks = total > waited ? total - waited : 0;
    }
}

void Simulation::set_team_bounds(const std::vector<double>& bounds) {
    bool ok = bounds.size() >= 2 && bounds.front() == 0.0 && bounds.back() == 1.0 &&
              bounds.size() - 1 <= static_cast<std::size_t>(TeamBarrier::kTracked);
    for (std::size_t k = 1; ok && k < bounds.size(); ++k) ok = bounds[k] >= bounds[k - 1];
    if (!ok)
        throw std::invalid_argument("Simulation::set_team_bounds: the cuts must start at 0, end at 1, not decrease, "
                                    "and be at most " + std::to_string(TeamBarrier::kTracked + 1) + " values");
    team_bounds_ = bounds;
    std::copy(bounds.begin(), bounds.end(), team_target_.begin());
    team_target_size_ = bounds.size();
    team_work_.assign(bounds.size() - 1, TeamWork{});
}

void Simulation::balance_team(int nt) {
    // Cores of one machine are not always equally fast (virtual machines, hybrid CPUs): the parts are
    // resized so that every thread works equally long. A thread's speed is its share over its work
    // time; the new shares are proportional to the speeds, reached by an exponential filter so that a
    // single disturbed step moves them little. Only which thread takes a unit changes, never what the
    // unit computes: results stay bitwise the same.
    const std::size_t unt = static_cast<std::size_t>(nt);
    if (nt <= 1 || nt > TeamBarrier::kTracked) return;
    if (team_bounds_.size() != unt + 1 || team_work_.size() != unt || team_target_size_ != unt + 1) {
        team_bounds_.resize(unt + 1);
        for (std::size_t k = 0; k <= unt; ++k) team_bounds_[k] = static_cast<double>(k) / static_cast<double>(nt);
        std::copy(team_bounds_.begin(), team_bounds_.end(), team_target_.begin());
        team_target_size_ = unt + 1;
        team_work_.assign(unt, TeamWork{});
        return;
    }
    if (!options.balance_threads) return;
    double speed[TeamBarrier::kTracked], total = 0;
    for (std::size_t k = 0; k < unt; ++k) {
        const double work = static_cast<double>(team_work_[k].ticks);
        if (!(work > 0)) return;  // a thread without a measurement (the first step, an error)
        speed[k] = (team_bounds_[k + 1] - team_bounds_[k]) / work;
        total += speed[k];
    }
    constexpr double kGain = 0.2;                 // filter weight of the newest step
    const double floor = 0.2 / static_cast<double>(nt);  // no thread's share below a fifth of equal
    double acc = 0, shares[TeamBarrier::kTracked], sum = 0;
    for (std::size_t k = 0; k < unt; ++k) {
        const double old = team_target_[k + 1] - team_target_[k];
        shares[k] = std::max(floor, old + kGain * (speed[k] / total - old));
        sum += shares[k];
    }
    for (std::size_t k = 0; k < unt; ++k) {
        team_target_[k] = acc;
        acc += shares[k] / sum;
    }
    team_target_[unt] = 1.0;
    // Publish the target only when a cut has moved by 3/4 of a particle chunk: the filtered shares
    // move a little every step, and every write of team_bounds_ costs the other threads a cache-line
    // transfer; every chunk that changes hands moves its particles' and bonds' lines between the cores.
    const double n_chunks = std::ceil(static_cast<double>(state.size()) / static_cast<double>(kParticleChunk));
    bool publish = false;
    for (std::size_t k = 1; k < unt; ++k)
        publish = publish || std::abs(team_target_[k] - team_bounds_[k]) * n_chunks >= 0.75;
    if (publish) std::copy(team_target_.begin(), team_target_.begin() + static_cast<std::ptrdiff_t>(unt + 1), team_bounds_.begin());
}

void Simulation::step_end() {
    const bool with_contacts = any_contacts();
    const std::size_t n_chunks = (state.size() + kParticleChunk - 1) / kParticleChunk;
    ContactStats cs;
    if (with_contacts) cs = contacts_.finish(tools, dt_);  // rethrows a failed neighbour-list rebuild
    contact_stats_ = cs;
    energy_.contact_damping += cs.damping_power * dt_;
    energy_.friction += cs.friction_power * dt_;
    // partial sums in chunk order: identical whatever the thread count
    const double* sums = integrate_sums_.data();
    double kin = 0, ext = 0, damp = 0, visc = 0, con = 0, roll_power = 0;
    for (std::size_t c = 0; c < n_chunks; ++c) {
        const double* q = sums + kSums * c;
        kin += q[0];
        ext += q[1];
        damp += q[2];
        visc += q[3];
        con += q[4];
    }
    const double dt = dt_;
    energy_.kinetic = kin;
    energy_.work_external += ext * dt;
    energy_.local_damping += damp * dt;
    energy_.viscous_damping += visc * dt;
    energy_.work_constraints += con * dt;
    if (with_contacts) {
        // rolling resistance dissipates -tau . omega at mid-step (omega before and after the update)
        for (std::size_t c = 0; c < n_chunks; ++c) roll_power -= sums[kSums * c + 5];
        for (std::size_t c = 0; c < n_chunks; ++c) roll_power -= sums[kSums * c + 6];
        energy_.rolling_friction += 0.5 * roll_power * dt;
    }
    forces_zero_ = true;
    double tool_work = 0;
    for (Tool& t : tools) {
        t.advance(time_, dt_, options.gravity);
        tool_work += t.work_on_particles;
    }
    energy_.work_tools = tool_work;
    time_ += dt_;
    ++steps_;
    check_blow_up(steps_ % static_cast<std::size_t>(options.check_interval) == 0);
}

void Simulation::step_team(const TeamPart& part) {
    const bool with_contacts = any_contacts();
    if (with_contacts && contacts_.pairs_due() && !contacts_.team_pairs(state, bonds, dt_, part, barrier_))
        return;  // finish() rethrows
    const std::size_t n = state.size();
    const std::size_t n_chunks = (n + kParticleChunk - 1) / kParticleChunk;
    // contiguous ranges of chunks per thread (the ranges depend on the team, what a chunk computes does not)
    const std::size_t c0 = part.begin(n_chunks), c1 = part.end(n_chunks);
    const Vec3* roll = with_contacts ? contacts_.rolling_torques().data() : nullptr;
    for (std::size_t c = c0; c < c1; ++c) {
        const std::size_t p0 = c * kParticleChunk, p1 = std::min(n, p0 + kParticleChunk);
        double* sums = integrate_sums_.data() + kSums * c;
        if (with_contacts) {
            contacts_.chunk_loads(state, tools, c, time_, dt_);
            double pre = 0;
            for (std::size_t p = p0; p < p1; ++p) pre += roll[p].dot(state.w[p]);
            sums[5] = pre;
        }
        integrate_chunk(c, sums);
        if (with_contacts) {
            contacts_.chunk_moved(state, c);
            double post = 0;
            for (std::size_t p = p0; p < p1; ++p) post += roll[p].dot(state.w[p]);
            sums[6] = post;
        }
        for (std::size_t p = p0; p < p1; ++p) {  // for the next step, while the chunk is in cache
            state.f[p].setZero();
            state.t[p].setZero();
        }
    }
}

template <bool Dof, bool Ext, bool Damp>
void Simulation::integrate_range(std::size_t p0, std::size_t p1, double* sums) {
    const double dt = dt_, half_dt = 0.5 * dt, quarter_dt2 = 0.25 * dt * dt;
    const double alpha = options.local_damping, eta = options.viscous_damping;
    const double gx = options.gravity.x(), gy = options.gravity.y(), gz = options.gravity.z();
    const double* __restrict mass = state.mass.data();
    const double* __restrict inertia = state.inertia.data();
    const double* __restrict fb = state.f.data()->data();
    const double* __restrict tb = state.t.data()->data();
    double* __restrict xb = state.x.data()->data();
    double* __restrict vb = state.v.data()->data();
    double* __restrict wb = state.w.data()->data();
    double* __restrict qb = state.q.data()->coeffs().data();  // x, y, z, w
    double kin = 0, ext = 0, damp = 0, visc = 0, con = 0;
    for (std::size_t p = p0; p < p1; ++p) {
        const double m = mass[p], I = inertia[p];
        double* v = vb + 3 * p;
        double* w = wb + 3 * p;
        double F[3] = {fb[3 * p] + m * gx, fb[3 * p + 1] + m * gy, fb[3 * p + 2] + m * gz};
        double T[3] = {tb[3 * p], tb[3 * p + 1], tb[3 * p + 2]};
        if constexpr (Ext) {
            const Vec3& fe = state.f_external[p];
            const Vec3& te = state.t_external[p];
            for (int k = 0; k < 3; ++k) {
                F[k] = fb[3 * p + k] + fe[k] + m * options.gravity[k];  // same sum as without Ext, plus fe
                T[k] += te[k];
            }
        }
        const double v_old[3] = {v[0], v[1], v[2]}, w_old[3] = {w[0], w[1], w[2]};
        const double dt_m = dt / m, dt_I = dt / I;
        double v_new[3], w_new[3];
        double Fd[3] = {0, 0, 0}, Td[3] = {0, 0, 0}, Fv[3] = {0, 0, 0}, Tv[3] = {0, 0, 0};
        for (int k = 0; k < 3; ++k) {
            if constexpr (Damp) {
                if (alpha > 0) {
                    Fd[k] = -alpha * std::abs(F[k]) * (v_old[k] > 0 ? 1.0 : (v_old[k] < 0 ? -1.0 : 0.0));
                    Td[k] = -alpha * std::abs(T[k]) * (w_old[k] > 0 ? 1.0 : (w_old[k] < 0 ? -1.0 : 0.0));
                }
                Fv[k] = -eta * m * v_old[k];
                Tv[k] = -eta * I * w_old[k];
                v_new[k] = v_old[k] + (F[k] + Fd[k] + Fv[k]) * dt_m;
                w_new[k] = w_old[k] + (T[k] + Td[k] + Tv[k]) * dt_I;
            } else {
                v_new[k] = v_old[k] + F[k] * dt_m;
                w_new[k] = w_old[k] + T[k] * dt_I;
            }
        }
        bool fix_rot = false;
        if constexpr (Dof) {
            const std::uint8_t dof = state.dof[p];
            double p_con = 0;
            for (int k = 0; k < 3; ++k) {
                if (dof & (1u << k)) {
                    v_new[k] = state.v_prescribed[p][k];
                    // reaction force needed to impose the velocity, times the mid-step velocity
                    p_con += (m * (v_new[k] - v_old[k]) / dt - F[k]) * 0.5 * (v_new[k] + v_old[k]);
                    Fd[k] = 0;
                    Fv[k] = 0;
                }
            }
            if (dof & kFixRot) {
                fix_rot = true;
                double pr = 0;
                for (int k = 0; k < 3; ++k) {
                    w_new[k] = state.w_prescribed[p][k];
                    pr += (I * (w_new[k] - w_old[k]) / dt - T[k]) * (0.5 * (w_new[k] + w_old[k]));
                    Td[k] = 0;
                }
                p_con += pr;
            }
            con += p_con;
        }
        if constexpr (Damp || Ext) {
            double v_mid[3], w_mid[3];
            for (int k = 0; k < 3; ++k) v_mid[k] = 0.5 * (v_old[k] + v_new[k]), w_mid[k] = 0.5 * (w_old[k] + w_new[k]);
            auto dot = [](const double* a, const double* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; };
            if constexpr (Damp) {
                damp += -(dot(Fd, v_mid) + (fix_rot ? 0.0 : dot(Td, w_mid)));
                visc += -(dot(Fv, v_mid) + (fix_rot ? 0.0 : dot(Tv, w_mid)));
            }
            if constexpr (Ext) ext += dot(state.f_external[p].data(), v_mid) + dot(state.t_external[p].data(), w_mid);
        }
        kin += 0.5 * m * (v_new[0] * v_new[0] + v_new[1] * v_new[1] + v_new[2] * v_new[2]) +
               0.5 * I * (w_new[0] * w_new[0] + w_new[1] * w_new[1] + w_new[2] * w_new[2]);
        double* x = xb + 3 * p;
        for (int k = 0; k < 3; ++k) {
            v[k] = v_new[k];
            w[k] = w_new[k];
            x[k] += v_new[k] * dt;
        }
        // q <- normalise(exp(w dt / 2) q): cos/sin series for small angles (|w| dt / 2 < 0.01)
        const double h2 = quarter_dt2 * (w_new[0] * w_new[0] + w_new[1] * w_new[1] + w_new[2] * w_new[2]);
        double c, s_over;  // cos(h), sin(h)/h * dt/2
        if (h2 < 1e-4) {
            c = 1.0 - h2 * (0.5 - h2 * (1.0 / 24.0));
            s_over = half_dt * (1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0)));
        } else {
            const double h = std::sqrt(h2);
            c = std::cos(h);
            s_over = half_dt * std::sin(h) / h;
        }
        const double sx = s_over * w_new[0], sy = s_over * w_new[1], sz = s_over * w_new[2];
        double* q = qb + 4 * p;
        const double qx = q[0], qy = q[1], qz = q[2], qw = q[3];
        const double nw = c * qw - sx * qx - sy * qy - sz * qz;
        const double nx = c * qx + sx * qw + sy * qz - sz * qy;
        const double ny = c * qy - sx * qz + sy * qw + sz * qx;
        const double nz = c * qz + sx * qy - sy * qx + sz * qw;
        const double inv = 1.0 / std::sqrt(nw * nw + nx * nx + ny * ny + nz * nz);
        q[0] = nx * inv;
        q[1] = ny * inv;
        q[2] = nz * inv;
        q[3] = nw * inv;
    }
    sums[0] = kin;
    sums[1] = ext;
    sums[2] = damp;
    sums[3] = visc;
    sums[4] = con;
}

void Simulation::integrate_chunk(std::size_t c, double* sums) {
    static_assert(sizeof(Vec3) == 3 * sizeof(double) && sizeof(Quat) == 4 * sizeof(double));
    const std::size_t n = state.size();
    const bool any_damp = options.local_damping > 0 || options.viscous_damping > 0;
    using Range = void (Simulation::*)(std::size_t, std::size_t, double*);
    // variants 2..7 (prescribed DOF or external loads); 0 and 1 (free particles) take the kernel
    static constexpr Range kRanges[6] = {
        &Simulation::integrate_range<false, true, false>, &Simulation::integrate_range<false, true, true>,
        &Simulation::integrate_range<true, false, false>, &Simulation::integrate_range<true, false, true>,
        &Simulation::integrate_range<true, true, false>,  &Simulation::integrate_range<true, true, true>};
    // Each chunk is integrated by the leanest loop that covers the terms its particles use (prescribed
    // DOF: scanned every step, so later changes to the state are honoured; external loads: scanned at
    // the start of every run() (scan_external_loads), 48 bytes per particle that are almost always
    // zero; damping options); which loop runs depends on the chunk only, never on the thread count.
    const std::size_t p0 = c * kParticleChunk, p1 = std::min(n, p0 + kParticleChunk), m = p1 - p0;
    const bool dof = any_nonzero(state.dof.data() + p0, m);
    const bool ext = c < chunk_external_.size() && chunk_external_[c] != 0;
    const int variant = (dof ? 4 : 0) + (ext ? 2 : 0) + (any_damp ? 1 : 0);
    if (variant <= 1) {  // free particles, damped or not: vectorised kernel
        ParticleStepArgs a;
        a.dt = dt_;
        for (int k = 0; k < 3; ++k) a.gravity[k] = options.gravity[k];
        a.local_damping = options.local_damping;
        a.viscous_damping = options.viscous_damping;
        a.n = m;
        a.mass = state.mass.data() + p0;
        a.inertia = state.inertia.data() + p0;
        a.f = state.f[p0].data();
        a.t = state.t[p0].data();
        a.x = state.x[p0].data();
        a.v = state.v[p0].data();
        a.w = state.w[p0].data();
        a.q = state.q[p0].coeffs().data();
        const ParticleStepSums r = leapfrog_free_particles(a);
        sums[0] = r.kinetic;
        sums[1] = 0;
        sums[2] = r.damped;
        sums[3] = r.viscous;
        sums[4] = 0;
    } else {
        (this->*kRanges[variant - 2])(p0, p1, sums);
    }
}

const EnergyAccount& Simulation::update_energy() {
    energy_.bond_strain = bonds.strain_energy();
    energy_.contact_elastic = contact_stats_.elastic_energy;
    double gp = 0;
    for (std::size_t p = 0; p < state.size(); ++p) gp -= state.mass[p] * options.gravity.dot(state.x[p] - x0_[p]);
    energy_.gravity_potential = gp;
    return energy_;
}

void Simulation::check_blow_up(bool full) {
    auto fail = [this](const std::string& why) {
        std::ostringstream os;
        os << "simulation blew up at t = " << time_ << " s (step " << steps_ << ", dt = " << dt_ << " s): " << why;
        throw SimulationBlowUp(os.str());
    };
    if (!std::isfinite(energy_.kinetic)) fail("non-finite kinetic energy (NaN or overflow)");
    if (!full) return;
    for (std::size_t p = 0; p < state.size(); ++p)
        if (!state.x[p].allFinite()) fail("non-finite position of particle " + std::to_string(p));
    update_energy();
    // energy released by gravity (-gravity_potential > 0 when the particles have descended) is a source too
    const double scale = std::abs(energy_.initial) + std::abs(energy_.work_in()) +
                         std::max(0.0, -energy_.gravity_potential) + options.energy_floor;
    const double held = energy_.kinetic + energy_.bond_strain;
    if (held > options.runaway_factor * scale)
        fail("energy runaway: kinetic + strain energy " + format_value(held) + " J exceeds " +
             format_value(options.runaway_factor) + " x (initial energy + work in) = " +
             format_value(options.runaway_factor * scale) + " J");
}

void Simulation::run_until(double t_end, const std::function<void(const Simulation&)>& observer, std::size_t every) {
    if (time_ + 0.5 * dt_ < t_end)
        run(std::numeric_limits<std::size_t>::max(), [&] {
            if (observer && every > 0 && steps_ % every == 0) observer(*this);
            return time_ + 0.5 * dt_ < t_end;
        });
    if (observer) observer(*this);
}

}  // namespace stalk
