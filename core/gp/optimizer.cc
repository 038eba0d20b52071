#include "gpmap/gp/optimizer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlopt.hpp>
#include <random>
#include <sstream>

namespace gpmap {
namespace {

// A cost NLopt can work with when the objective fails.
constexpr double kFailureCost = 1e30;

struct Counted {
  explicit Counted(Objective* o) : objective(o) {}
  Objective* objective;
  int evaluations = 0;
  double best_cost = std::numeric_limits<double>::infinity();
  Eigen::VectorXd best_x;
};

double Call(Counted& counted, const Eigen::VectorXd& x, Eigen::VectorXd* gradient) {
  ++counted.evaluations;
  double cost = counted.objective->Evaluate(x, gradient);
  if (!std::isfinite(cost) || (gradient && !gradient->allFinite())) {
    cost = kFailureCost;
    if (gradient) gradient->setZero(x.size());
  }
  if (cost < counted.best_cost) {
    counted.best_cost = cost;
    counted.best_x = x;
  }
  return cost;
}

double NloptCallback(unsigned n, const double* x, double* gradient, void* data) {
  auto& counted = *static_cast<Counted*>(data);
  const Eigen::Map<const Eigen::VectorXd> point(x, n);
  if (gradient) {
    Eigen::VectorXd g(n);
    const double cost = Call(counted, point, &g);
    std::copy(g.data(), g.data() + n, gradient);
    return cost;
  }
  return Call(counted, point, nullptr);
}

std::string ResultText(nlopt::result result) {
  switch (result) {
    case nlopt::SUCCESS:
      return "success";
    case nlopt::STOPVAL_REACHED:
      return "stop value reached";
    case nlopt::FTOL_REACHED:
      return "relative tolerance on the cost reached";
    case nlopt::XTOL_REACHED:
      return "relative tolerance on the parameters reached";
    case nlopt::MAXEVAL_REACHED:
      return "evaluation limit reached";
    case nlopt::MAXTIME_REACHED:
      return "time limit reached";
    default:
      return "nlopt result " + std::to_string(static_cast<int>(result));
  }
}

nlopt::algorithm NloptAlgorithm(OptimizerAlgorithm algorithm) {
  switch (algorithm) {
    case OptimizerAlgorithm::kLbfgs:
    case OptimizerAlgorithm::kSimulatedAnnealing:
      return nlopt::LD_LBFGS;
    case OptimizerAlgorithm::kSlsqp:
      return nlopt::LD_SLSQP;
    case OptimizerAlgorithm::kNelderMead:
      return nlopt::LN_NELDERMEAD;
    case OptimizerAlgorithm::kDirect:
      return nlopt::GN_DIRECT_L;
    case OptimizerAlgorithm::kCrs:
      return nlopt::GN_CRS2_LM;
    case OptimizerAlgorithm::kMlsl:
      return nlopt::G_MLSL_LDS;
  }
  return nlopt::LD_LBFGS;
}

bool IsGlobal(OptimizerAlgorithm algorithm) {
  return algorithm == OptimizerAlgorithm::kDirect || algorithm == OptimizerAlgorithm::kCrs ||
         algorithm == OptimizerAlgorithm::kMlsl;
}

std::vector<double> ToStd(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }

Eigen::VectorXd Clamp(const Eigen::VectorXd& x, const OptimizerOptions& options) {
  Eigen::VectorXd clamped = x;
  if (options.lower_bounds.size()) clamped = clamped.cwiseMax(options.lower_bounds);
  if (options.upper_bounds.size()) clamped = clamped.cwiseMin(options.upper_bounds);
  return clamped;
}

// One NLopt run; returns the termination text. If `type` is not null it receives kBudgetSpent
// when the evaluation budget (or a forced stop) ended the run, kFailed when NLopt failed, and
// kConverged otherwise.
std::string RunNlopt(Counted& counted, OptimizerAlgorithm algorithm, Eigen::VectorXd& x,
                     const OptimizerOptions& options, int max_evaluations,
                     OptimizerTermination* type = nullptr) {
  OptimizerTermination ignored;
  if (type == nullptr) type = &ignored;
  *type = OptimizerTermination::kConverged;
  const unsigned n = static_cast<unsigned>(x.size());
  try {
    nlopt::opt opt(NloptAlgorithm(algorithm), n);
    if (options.lower_bounds.size()) opt.set_lower_bounds(ToStd(options.lower_bounds));
    if (options.upper_bounds.size()) opt.set_upper_bounds(ToStd(options.upper_bounds));
    opt.set_min_objective(NloptCallback, &counted);
    opt.set_maxeval(std::max(1, max_evaluations));
    opt.set_ftol_rel(options.relative_tolerance);
    opt.set_xtol_rel(options.relative_tolerance);
    if (algorithm == OptimizerAlgorithm::kMlsl) {
      nlopt::opt local(nlopt::LD_LBFGS, n);
      local.set_ftol_rel(options.relative_tolerance);
      local.set_xtol_rel(options.relative_tolerance);
      local.set_maxeval(std::max(10, max_evaluations / 10));
      opt.set_local_optimizer(local);
    }
    std::vector<double> point = ToStd(x);
    double cost = 0.0;
    const nlopt::result result = opt.optimize(point, cost);
    x = Eigen::Map<Eigen::VectorXd>(point.data(), n);
    if (result == nlopt::MAXEVAL_REACHED || result == nlopt::MAXTIME_REACHED) {
      *type = OptimizerTermination::kBudgetSpent;
    }
    return ResultText(result);
  } catch (const nlopt::roundoff_limited&) {
    return "stopped by roundoff (converged as far as floating point allows)";
  } catch (const nlopt::forced_stop&) {
    *type = OptimizerTermination::kBudgetSpent;
    return "forced stop";
  } catch (const std::exception& error) {
    *type = OptimizerTermination::kFailed;
    return std::string("nlopt failure: ") + error.what();
  }
}

void FillBounds(const OptimizerOptions& options, OptimizerSummary* summary) {
  summary->at_bounds.clear();
  for (int i = 0; i < summary->x.size(); ++i) {
    const bool low =
        options.lower_bounds.size() && std::abs(summary->x[i] - options.lower_bounds[i]) <= 1e-6;
    const bool high =
        options.upper_bounds.size() && std::abs(summary->x[i] - options.upper_bounds[i]) <= 1e-6;
    if (low || high) summary->at_bounds.push_back(i);
  }
}

OptimizerSummary Anneal(Counted& counted, const Eigen::VectorXd& start,
                        const OptimizerOptions& options, int proposals) {
  std::mt19937_64 random(options.seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_int_distribution<int> coordinate(0, static_cast<int>(start.size()) - 1);
  Eigen::VectorXd x = Clamp(start, options);
  double cost = Call(counted, x, nullptr);
  OptimizerSummary summary;
  summary.initial_cost = cost;
  Eigen::VectorXd best_x = x;
  double best_cost = cost;
  const double initial_temperature =
      options.annealing.initial_temperature * std::max(1.0, std::abs(cost));
  double temperature = initial_temperature;
  for (int step = 0; step < proposals; ++step) {
    temperature *= options.annealing.cooling;  // cool(T)
    Eigen::VectorXd proposal = x;              // neighbour(x)
    const int i = coordinate(random);
    proposal[i] +=
        options.annealing.step * std::sqrt(temperature / initial_temperature) * normal(random);
    proposal = Clamp(proposal, options);
    const double proposal_cost = Call(counted, proposal, nullptr);
    if (std::exp(-(proposal_cost - cost) / temperature) > uniform(random)) {
      x = proposal;
      cost = proposal_cost;
    }
    if (proposal_cost < best_cost) {
      best_x = proposal;
      best_cost = proposal_cost;
    }
  }
  summary.x = best_x;
  summary.final_cost = best_cost;
  summary.algorithm = "simulated annealing";
  summary.termination =
      "proposal budget spent (final temperature " + std::to_string(temperature) + ")";
  summary.termination_type = std::isfinite(best_cost) && best_cost < kFailureCost
                                 ? OptimizerTermination::kBudgetSpent
                                 : OptimizerTermination::kFailed;
  return summary;
}

}  // namespace

absl::StatusOr<OptimizerAlgorithm> ParseOptimizerAlgorithm(std::string_view name) {
  return ParseEnumName<OptimizerAlgorithm>(kOptimizerAlgorithmNames, "optimizer", name);
}

bool UsesGradients(OptimizerAlgorithm algorithm) {
  return algorithm != OptimizerAlgorithm::kNelderMead && algorithm != OptimizerAlgorithm::kDirect &&
         algorithm != OptimizerAlgorithm::kCrs;
}

absl::Status CheckDerivativeFree(OptimizerAlgorithm algorithm, std::string_view what) {
  if (!UsesGradients(algorithm)) return absl::OkStatus();
  std::string choices;
  for (const EnumName<OptimizerAlgorithm>& entry : kOptimizerAlgorithmNames) {
    if (UsesGradients(entry.value)) continue;
    choices += (choices.empty() ? "" : ", ") + std::string(entry.name);
  }
  return absl::InvalidArgumentError(std::string(what) + " has no gradient: it needs a " +
                                    "derivative-free optimizer (" + choices + "), not " +
                                    OptimizerAlgorithmName(algorithm));
}

const char* OptimizerAlgorithmName(OptimizerAlgorithm algorithm) {
  return EnumNameOf<OptimizerAlgorithm>(kOptimizerAlgorithmNames, algorithm);
}

absl::Status OptimizerOptions::Validate(int dimension) const {
  if (dimension < 1) return absl::InvalidArgumentError("nothing to optimise");
  if (lower_bounds.size() && lower_bounds.size() != dimension) {
    return absl::InvalidArgumentError("lower_bounds has the wrong size");
  }
  if (upper_bounds.size() && upper_bounds.size() != dimension) {
    return absl::InvalidArgumentError("upper_bounds has the wrong size");
  }
  if (lower_bounds.size() && upper_bounds.size() &&
      (lower_bounds.array() > upper_bounds.array()).any()) {
    return absl::InvalidArgumentError("a lower bound exceeds its upper bound");
  }
  if (IsGlobal(algorithm) && (!lower_bounds.size() || !upper_bounds.size())) {
    return absl::InvalidArgumentError(std::string(OptimizerAlgorithmName(algorithm)) +
                                      " is a global method and needs lower and upper bounds");
  }
  if (max_evaluations < 1) return absl::InvalidArgumentError("max_evaluations must be >= 1");
  if (!(relative_tolerance > 0))
    return absl::InvalidArgumentError("relative_tolerance must be > 0");
  if (restarts < 0) return absl::InvalidArgumentError("restarts must be >= 0");
  if (!(annealing.cooling > 0 && annealing.cooling < 1)) {
    return absl::InvalidArgumentError("annealing.cooling must be in (0, 1)");
  }
  if (!(annealing.initial_temperature > 0) || !(annealing.step > 0)) {
    return absl::InvalidArgumentError("annealing temperature and step must be > 0");
  }
  return absl::OkStatus();
}

std::string OptimizerSummary::ToString() const {
  std::ostringstream out;
  out << algorithm << ": cost " << initial_cost << " -> " << final_cost << " in " << evaluations
      << " evaluations (" << termination << ")";
  if (!at_bounds.empty()) {
    out << "; at bounds:";
    for (int i : at_bounds) out << " " << i;
  }
  return out.str();
}

OptimizerSummary SimulatedAnnealing(Objective& objective, const Eigen::VectorXd& start,
                                    const OptimizerOptions& options) {
  OptimizerSummary summary;
  if (absl::Status status = options.Validate(static_cast<int>(start.size())); !status.ok()) {
    summary.x = start;
    summary.termination = std::string(status.message());
    return summary;
  }
  Counted counted(&objective);
  summary = Anneal(counted, start, options, options.max_evaluations - 1);
  summary.evaluations = counted.evaluations;
  FillBounds(options, &summary);
  return summary;
}

OptimizerSummary Minimize(Objective& objective, const Eigen::VectorXd& start,
                          const OptimizerOptions& options) {
  OptimizerSummary summary;
  summary.algorithm = OptimizerAlgorithmName(options.algorithm);
  summary.x = start;
  if (absl::Status status = options.Validate(static_cast<int>(start.size())); !status.ok()) {
    summary.termination = std::string(status.message());
    return summary;
  }
  if (objective.dimension() != start.size()) {
    summary.termination = "start point has the wrong dimension";
    return summary;
  }
  Counted counted(&objective);
  Eigen::VectorXd x = Clamp(start, options);
  std::string termination;
  OptimizerTermination type = OptimizerTermination::kConverged;
  if (options.algorithm == OptimizerAlgorithm::kSimulatedAnnealing) {
    // Half the budget anneals, the rest refines (thesis: annealing, then a local optimiser).
    const int proposals =
        options.annealing.refine ? options.max_evaluations / 2 : options.max_evaluations - 1;
    OptimizerSummary annealed = Anneal(counted, x, options, proposals);
    summary.initial_cost = annealed.initial_cost;
    x = annealed.x;
    termination = annealed.termination;
    type = OptimizerTermination::kBudgetSpent;
    if (options.annealing.refine) {
      termination +=
          "; refined by lbfgs: " + RunNlopt(counted, OptimizerAlgorithm::kLbfgs, x, options,
                                            options.max_evaluations - counted.evaluations, &type);
    }
  } else {
    summary.initial_cost = Call(counted, x, nullptr);
    termination = RunNlopt(counted, options.algorithm, x, options, options.max_evaluations, &type);
    if (IsGlobal(options.algorithm) && options.algorithm != OptimizerAlgorithm::kMlsl) {
      // Polish the global result locally.
      Eigen::VectorXd polished = counted.best_x;
      OptimizerTermination polish_type;
      termination += "; polished by lbfgs: " +
                     RunNlopt(counted, OptimizerAlgorithm::kLbfgs, polished, options,
                              std::max(20, options.max_evaluations / 4), &polish_type);
      if (polish_type == OptimizerTermination::kFailed) type = polish_type;
    }
  }
  std::mt19937_64 random(options.seed + 17);
  for (int restart = 0; restart < options.restarts; ++restart) {
    Eigen::VectorXd from(start.size());
    for (int i = 0; i < from.size(); ++i) {
      if (options.lower_bounds.size() && options.upper_bounds.size() &&
          std::isfinite(options.lower_bounds[i]) && std::isfinite(options.upper_bounds[i])) {
        from[i] = std::uniform_real_distribution<double>(options.lower_bounds[i],
                                                         options.upper_bounds[i])(random);
      } else {
        from[i] = start[i] + std::normal_distribution<double>(0.0, 1.0)(random);
      }
    }
    from = Clamp(from, options);
    RunNlopt(counted, OptimizerAlgorithm::kLbfgs, from, options, options.max_evaluations);
  }
  if (options.restarts > 0)
    termination += "; best of " + std::to_string(options.restarts + 1) + " runs";
  // The best point seen, whichever run found it.
  summary.x = counted.best_x.size() ? counted.best_x : x;
  summary.final_cost = counted.best_cost;
  summary.evaluations = counted.evaluations;
  summary.termination = termination;
  if (!(std::isfinite(summary.final_cost) && summary.final_cost < kFailureCost)) {
    type = OptimizerTermination::kFailed;
  }
  summary.termination_type = type;
  FillBounds(options, &summary);
  // Leave the objective at the returned point (objectives that hold state, such as a GP, then
  // match the summary).
  Eigen::VectorXd unused;
  objective.Evaluate(summary.x, nullptr);
  return summary;
}

}  // namespace gpmap
