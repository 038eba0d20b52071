// Minimisers for hyperparameter learning: NLopt's local and global algorithms, simulated
// annealing (thesis algorithm 1) and annealing followed by local refinement.
//
// Every minimiser takes an Objective, a start point and an Options struct with documented
// defaults and a Validate(), and returns an OptimizerSummary: start and end cost, evaluations,
// why it stopped, and which parameters ended on a bound (so a fit pinned at its bounds is
// visible, not silent). Objective failures (non-finite values) count as +infinity-like costs.
//
// Thread-safety: a call owns its objective for its duration.
#ifndef GPMAP_GP_OPTIMIZER_H_
#define GPMAP_GP_OPTIMIZER_H_

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/gp/enum_names.h"

namespace gpmap {

class Objective {
 public:
  virtual ~Objective() = default;
  virtual int dimension() const = 0;
  // The cost at x; if `gradient` is not null, fills it (resized to dimension()).
  virtual double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) = 0;
};

// An Objective from a callable, for tests and small problems.
class FunctionObjective : public Objective {
 public:
  using Function = std::function<double(const Eigen::VectorXd&, Eigen::VectorXd*)>;
  FunctionObjective(int dimension, Function function)
      : dimension_(dimension), function_(std::move(function)) {}
  int dimension() const override { return dimension_; }
  double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) override {
    return function_(x, gradient);
  }

 private:
  int dimension_;
  Function function_;
};

enum class OptimizerAlgorithm {
  kLbfgs,               // NLopt LD_LBFGS: local, gradient-based (default)
  kSlsqp,               // NLopt LD_SLSQP: local, gradient-based
  kNelderMead,          // NLopt LN_NELDERMEAD: local, derivative-free
  kDirect,              // NLopt GN_DIRECT_L: global, derivative-free, needs bounds
  kCrs,                 // NLopt GN_CRS2_LM: global, derivative-free, needs bounds
  kMlsl,                // NLopt G_MLSL_LDS with L-BFGS: global multistart, needs bounds
  kSimulatedAnnealing,  // thesis algorithm 1, then L-BFGS refinement (see AnnealingOptions)
};

inline constexpr EnumName<OptimizerAlgorithm> kOptimizerAlgorithmNames[] = {
    {OptimizerAlgorithm::kLbfgs, "lbfgs"},
    {OptimizerAlgorithm::kSlsqp, "slsqp"},
    {OptimizerAlgorithm::kNelderMead, "neldermead"},
    {OptimizerAlgorithm::kDirect, "direct"},
    {OptimizerAlgorithm::kCrs, "crs"},
    {OptimizerAlgorithm::kMlsl, "mlsl"},
    {OptimizerAlgorithm::kSimulatedAnnealing, "sa"},
};
// "lbfgs", "slsqp", "neldermead", "direct", "crs", "mlsl", "sa"; errors list the choices.
absl::StatusOr<OptimizerAlgorithm> ParseOptimizerAlgorithm(std::string_view name);
const char* OptimizerAlgorithmName(OptimizerAlgorithm algorithm);
// Whether the algorithm needs the objective's gradient (L-BFGS, SLSQP, MLSL's local runs and
// annealing's refinement do); objectives without one need the others.
bool UsesGradients(OptimizerAlgorithm algorithm);
// kInvalidArgument naming `what` and the derivative-free choices unless !UsesGradients().
absl::Status CheckDerivativeFree(OptimizerAlgorithm algorithm, std::string_view what);

struct AnnealingOptions {
  // Starting temperature as a multiple of max(1, |initial cost|).
  double initial_temperature = 0.5;
  // T <- cooling * T after each proposal.
  double cooling = 0.995;
  // Standard deviation of a proposal step (one coordinate at a time), scaled by
  // sqrt(T / T0) so that steps shrink as the temperature falls.
  double step = 1.0;
  // Refine the annealing result with L-BFGS.
  bool refine = true;
};

struct OptimizerOptions {
  OptimizerAlgorithm algorithm = OptimizerAlgorithm::kLbfgs;
  // Bounds on x; empty means unbounded (global algorithms require both).
  Eigen::VectorXd lower_bounds;
  Eigen::VectorXd upper_bounds;
  int max_evaluations = 500;
  double relative_tolerance = 1e-8;
  // Extra local runs from random starts (uniform within the bounds, or the start point plus
  // N(0, 1) per coordinate that is unbounded on either side); the best result is kept.
  int restarts = 0;
  std::uint64_t seed = 1;
  AnnealingOptions annealing;

  absl::Status Validate(int dimension) const;
};

// Why a minimiser stopped, as Ceres' TerminationType: the first two leave a solution to use.
enum class OptimizerTermination {
  kConverged,       // a tolerance on the cost or the parameters was reached
  kBudgetSpent,     // max_evaluations (or annealing's proposals) spent: x is the best point seen
  kInvalidOptions,  // nothing ran (options or the start point were invalid); x is the start
  kFailed,          // the objective never gave a usable cost, or NLopt failed
};

struct OptimizerSummary {
  Eigen::VectorXd x;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  int evaluations = 0;
  std::string algorithm;
  OptimizerTermination termination_type = OptimizerTermination::kInvalidOptions;
  std::string termination;  // why it stopped, in words, e.g. "relative tolerance reached"
  // Indices of parameters within 1e-6 of a bound at the end.
  std::vector<int> at_bounds;

  // x is a point the objective evaluated to a finite cost (converged or budget spent).
  bool IsSolutionUsable() const {
    return termination_type == OptimizerTermination::kConverged ||
           termination_type == OptimizerTermination::kBudgetSpent;
  }
  std::string ToString() const;
};

// Minimises `objective` from `start`. Invalid options give a summary with kInvalidOptions and
// the reason in `termination`; nothing throws.
OptimizerSummary Minimize(Objective& objective, const Eigen::VectorXd& start,
                          const OptimizerOptions& options);

// Thesis algorithm 1 alone (no refinement, whatever options.annealing.refine says), within the
// bounds if given, for max_evaluations proposals.
OptimizerSummary SimulatedAnnealing(Objective& objective, const Eigen::VectorXd& start,
                                    const OptimizerOptions& options);

}  // namespace gpmap

#endif  // GPMAP_GP_OPTIMIZER_H_
