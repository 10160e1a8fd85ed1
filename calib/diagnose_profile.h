// The profile of the significant candidates of a screening round (calib/diagnose.h, CandidateScore):
// part of diagnose(), in its own file; not an interface of the library.
#pragma once

#include "calib/diagnose.h"

#include <Eigen/Dense>

#include <functional>
#include <string>
#include <vector>

namespace stalk::detail {

/// diagnose()'s number format in its log lines (prec significant digits).
std::string fmt(double v, int prec = 4);

/// What the profile needs of the diagnosis: its options, the measured rows, the model (a batch of points,
/// per-seed outputs over the common seeds, counted and cached by diagnose()), the whitening L^-1 and the log.
struct ProfileContext {
    const DiagnoseOptions& opt;
    const Eigen::VectorXd& ym;
    std::function<std::vector<Eigen::MatrixXd>(const std::vector<ModelPoint>&)> run;
    std::function<Eigen::VectorXd(const Eigen::VectorXd&)> whiten;
    std::function<void(const std::string&)> say;
};

/// Effect sizes of the profile: gamma_linear times 2^(k - (P - 1)/2), k = 0..P-1 (0.5, 1, 2 for P = 3),
/// inside the effect's bounds; a one-sided effect starts from at least half its screening step.
std::vector<double> profile_grid(const CandidateScore& c, int points);

/// Runs the profile on `cands` (the round's scores at `base`, Jall its fitted directions, m0 its seed-mean
/// output) and re-ranks them; see the definition for the waves and the rules.
void profile(const ProfileContext& ctx, std::vector<CandidateScore>& cands, const ModelPoint& base, const Eigen::MatrixXd& Jall,
             const Eigen::VectorXd& m0, bool structure_driven);

}  // namespace stalk::detail
