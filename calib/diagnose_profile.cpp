// The profile of a screening round's significant candidates (calib/diagnose_profile.h): the effects
// themselves run at a few sizes, in waves, and the candidates re-ranked by what each removes.
#include "calib/diagnose_profile.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace stalk::detail {

std::vector<double> profile_grid(const CandidateScore& c, int points) {
    const EffectInfo& e = effect_info(c.effect);
    double g1 = c.gamma_linear;
    if (e.one_sided() && g1 < 0.5 * e.step) g1 = 0.5 * e.step;
    if (!e.one_sided() && std::abs(g1) < 0.5 * e.step) g1 = std::copysign(0.5 * e.step, g1 != 0 ? g1 : c.z);
    std::vector<double> g;
    for (int k = 0; k < points; ++k) {
        const double v = std::clamp(g1 * std::exp2(k - 0.5 * (points - 1)), e.lower, e.upper);
        if (std::find(g.begin(), g.end(), v) == g.end()) g.push_back(v);
    }
    return g;
}

/// The profile of the significant candidates (see CandidateScore): each is run with the effect itself
/// at the sizes of profile_grid(), and the whitened residual left after projecting out the fitted
/// directions X is compared with the one at gamma = 0. While a candidate's best size is its outermost
/// one, the size is doubled (up to profile_expand times, inside its bounds): a saturating effect's
/// one-step estimate can be several times too small (softening 10 estimated at 1.6). The score test is
/// first order at gamma = 0: a large effect whose curve is not its linearisation (a seating toe of 0.6 mm
/// against a compliance whose first-order signature is alike) can score below an effect that fits it
/// worse. The significant candidates are re-ranked by what the effect itself removes (profile_gain);
/// whether anything is significant is still the score test's decision (the false-alarm rate is
/// unchanged), and the rest keep their order by p behind them.
void profile(const ProfileContext& ctx, std::vector<CandidateScore>& cands, const ModelPoint& base, const Eigen::MatrixXd& Jall,
             const Eigen::VectorXd& m0, bool structure_driven) {
    const DiagnoseOptions& opt = ctx.opt;
    // structure_driven: nothing is significant; the top candidate alone is profiled (for its size). Else the
    // significant ones, smallest p first, profile_candidates at a time, until some profiled one removes
    // something (a positive gain) or none is left: what it cost before when a leader explains the residual,
    // and a first-order ranking whose leaders all remove nothing (their linearisation fits, the effect
    // itself does not) is looked past instead of trusted. (Going on until several remove something let a
    // look-alike outbid the true effect: hidden softening, bond damping +61 against softening +52.)
    std::vector<std::size_t> pending;
    if (structure_driven && !cands.empty()) pending.push_back(0);
    for (std::size_t i = 0; !structure_driven && i < cands.size(); ++i)
        if (cands[i].p_adjusted < opt.alpha) pending.push_back(i);
    if (pending.empty()) return;
    // projector onto the complement of the fitted directions in the whitened space
    Eigen::MatrixXd X(Jall.rows(), Jall.cols());
    for (Eigen::Index j = 0; j < Jall.cols(); ++j) X.col(j) = ctx.whiten(Jall.col(j));
    const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(X);
    auto left = [&](const Eigen::VectorXd& mean) {
        const Eigen::VectorXd z = ctx.whiten(ctx.ym - mean);
        return (z - X * qr.solve(z)).squaredNorm();
    };
    const double chi0 = left(m0);
    std::map<std::size_t, std::vector<double>> sizes;  // per profiled candidate (index into cands): the sizes run
    auto evaluate = [&](const std::vector<std::pair<std::size_t, double>>& which) {  // (index into cands, gamma)
        std::vector<ModelPoint> pts;
        for (const auto& [c, g] : which) {
            ModelPoint p = base;
            p.effects.emplace_back(cands[c].effect, g);
            pts.push_back(p);
        }
        const std::vector<Eigen::MatrixXd> Y = ctx.run(pts);
        for (std::size_t k = 0; k < which.size(); ++k) {
            CandidateScore& c = cands[which[k].first];
            sizes[which[k].first].push_back(which[k].second);
            const Eigen::VectorXd mean = Y[k].rowwise().mean();
            const double gain = chi0 - left(mean);
            if (!c.profiled || gain > c.profile_gain) {
                c.profiled = true;
                c.profile_gain = gain;
                c.profile_gamma = which[k].second;
                const Eigen::VectorXd w = ctx.whiten(mean - m0);
                const Eigen::VectorXd change = w - X * qr.solve(w);
                c.profile_change.assign(change.data(), change.data() + change.size());
            }
        }
    };
    std::vector<std::size_t> chosen;
    std::size_t next = 0;
    int removing = 0;  // profiled candidates with a positive gain
    try {
        auto run_wave = [&](const std::vector<std::size_t>& wave, const std::string& what) {
            std::vector<std::pair<std::size_t, double>> batch;
            for (std::size_t c : wave)
                for (double g : profile_grid(cands[c], opt.profile_points)) batch.emplace_back(c, g);
            ctx.say("  profile of " + std::to_string(wave.size()) + (chosen.empty() ? "" : " more") + " " + what + " (" +
                    std::to_string(batch.size()) + " model points)");
            chosen.insert(chosen.end(), wave.begin(), wave.end());
            evaluate(batch);
            for (int it = 0; it < opt.profile_expand; ++it) {
                batch.clear();
                for (std::size_t c : wave) {
                    const CandidateScore& cs = cands[c];
                    const EffectInfo& e = effect_info(cs.effect);
                    double outer = 0;
                    for (double g : sizes[c]) outer = std::abs(g) > std::abs(outer) ? g : outer;
                    if (cs.profile_gamma != outer) continue;  // the best lies inside the sizes run
                    const double grown = std::clamp(2.0 * outer, e.lower, e.upper);
                    if (grown != outer) batch.emplace_back(c, grown);
                }
                if (batch.empty()) break;
                evaluate(batch);
            }
            for (std::size_t c : wave) removing += cands[c].profile_gain > 0 ? 1 : 0;
        };
        while (next < pending.size() && removing == 0) {
            std::vector<std::size_t> wave;
            while (next < pending.size() && static_cast<int>(wave.size()) < opt.profile_candidates)
                wave.push_back(pending[next++]);
            run_wave(wave, "significant candidates");
            if (structure_driven) break;
        }
        // the leader's near look-alikes among the significant candidates not profiled yet (one wave): the
        // waves stop at the first gain, and a candidate whose signature is nearly the leader's (or its
        // negative) could explain the same residual with its own physics
        if (!structure_driven && !chosen.empty()) {
            std::size_t lead = chosen.front();
            for (std::size_t c : chosen)
                if (cands[c].profile_gain > cands[lead].profile_gain) lead = c;
            std::vector<std::size_t> near;
            for (std::size_t k = next; k < pending.size(); ++k)
                for (const auto& [name, r] : cands[lead].correlation)
                    if (name == cands[pending[k]].effect && std::abs(r) >= opt.profile_neighbour_correlation) near.push_back(pending[k]);
            if (!near.empty()) run_wave(near, "significant candidates whose signatures are nearly " + cands[lead].effect + "'s");
        }
    } catch (const std::runtime_error& e) {
        ctx.say(std::string("  profile stopped (a point failed): ") + e.what());
        for (std::size_t i : chosen)
            if (!cands[i].profiled) cands[i].profile_gain = -INFINITY, cands[i].profiled = true;
    }
    // the profiled effects' changes of the data against each other (look_alikes)
    for (std::size_t i : chosen)
        for (std::size_t j : chosen) {
            if (i == j) continue;
            const Eigen::Map<const Eigen::VectorXd> a(cands[i].profile_change.data(),
                                                      static_cast<Eigen::Index>(cands[i].profile_change.size()));
            const Eigen::Map<const Eigen::VectorXd> b(cands[j].profile_change.data(),
                                                      static_cast<Eigen::Index>(cands[j].profile_change.size()));
            const double na = a.norm(), nb = b.norm();
            const double r = a.size() == b.size() && na > 0 && nb > 0 ? a.dot(b) / (na * nb) : 0.0;
            cands[i].profile_correlation.emplace_back(cands[j].effect, r);
        }
    for (std::size_t i : chosen) {
        std::string corr;
        for (const auto& [name, r] : cands[i].profile_correlation) corr += (corr.empty() ? "" : ", ") + name + " " + fmt(r, 3);
        ctx.say("    " + cands[i].effect + ": best of the profile at gamma " + fmt(cands[i].profile_gamma) + " " +
                effect_info(cands[i].effect).unit + ", projected chi2 lower by " + fmt(cands[i].profile_gain) +
                (corr.empty() ? "" : "; its change correlates with " + corr));
    }
    // re-rank: the profiled (significant) ones by gain, then the rest in their order by p
    std::stable_sort(cands.begin(), cands.end(), [](const CandidateScore& a, const CandidateScore& b) {
        if (a.profiled != b.profiled) return a.profiled;
        if (a.profiled) return a.profile_gain > b.profile_gain;
        return false;
    });
    for (std::size_t i = 0; i < cands.size(); ++i) cands[i].rank = static_cast<int>(i) + 1;
}
}  // namespace stalk::detail
