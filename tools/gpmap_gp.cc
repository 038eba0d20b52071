// gpmap-gp: the GP library from the command line.
//
//   gpmap-gp regress  --kernel SPEC --noise S2 --train FILE --test FILE --out FILE [options]
//   gpmap-gp classify --kernel SPEC --noise S2 --train FILE --test FILE --out FILE [options]
//   gpmap-gp multiclass --kernel SPEC --train FILE --test FILE --out FILE [--optimize lml]
//                       [--calibration loo|none]
//
// Writes one CSV row per test row ("mean,variance" for regress; "mean,variance,p" for classify;
// "label,p_0,...,p_{C-1}" for multiclass, whose training targets are integer classes 0..C-1)
// and prints a one-line JSON summary. Exit codes: 0 success, 2 bad command line or input,
// 1 numerical failure (factorisation or optimisation).
#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>

#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/kernel_spec.h"
#include "gpmap/gp/laplace_classifier.h"
#include "gpmap/gp/learning.h"
#include "gpmap/gp/multiclass.h"
#include "gpmap/gp/one_versus_rest.h"
#include "gpmap/gp/probabilistic_least_squares.h"
#include "gpmap/io/observation_csv.h"

namespace {

constexpr int kExitFailure = 1;
constexpr int kExitBadInput = 2;

struct Settings {
  std::string kernel = "se(ell=1,sf2=1)";
  double noise = 0.01;
  double mean = 0.0;
  std::string train, test, out;
  std::string optimize = "none";  // none | lml | loo
  std::string optimizer = "lbfgs";
  int max_evaluations = 500;
  int restarts = 0;
  // classify
  std::string method = "plsc";  // plsc | laplace
  // multiclass
  std::string calibration = "loo";         // loo | none
  std::string multiclass_method = "reid";  // reid | one-vs-rest
  std::string likelihood = "probit";
  double alpha = 1.0, beta = 0.0;
};

std::string JsonString(const std::string& text) {
  std::ostringstream out;
  out << '"';
  for (char c : text) {
    switch (c) {
      case '"':
        out << "\\\"";
        break;
      case '\\':
        out << "\\\\";
        break;
      case '\n':
        out << "\\n";
        break;
      case '\t':
        out << "\\t";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          out << "\\u" << std::hex << std::setw(4) << std::setfill('0') << static_cast<int>(c)
              << std::dec;
        } else {
          out << c;
        }
    }
  }
  out << '"';
  return out.str();
}

std::string JsonNumber(double value) {
  if (!std::isfinite(value)) return "null";
  std::ostringstream out;
  out << std::setprecision(12) << value;
  return out.str();
}

std::string ParametersJson(const std::vector<std::string>& names, const Eigen::VectorXd& values) {
  std::ostringstream out;
  out << "{";
  for (size_t i = 0; i < names.size(); ++i) {
    // Report natural values: log-space parameters are exponentiated (L off-diagonals are not).
    const size_t bracket = names[i].find("L[");
    int row = 0, column = 0;
    const bool raw = bracket != std::string::npos &&
                     std::sscanf(names[i].c_str() + bracket, "L[%d,%d]", &row, &column) == 2 &&
                     row != column;
    out << (i ? "," : "") << JsonString(names[i]) << ":"
        << JsonNumber(raw ? values[i] : std::exp(values[i]));
  }
  out << "}";
  return out.str();
}

std::string HyperparametersJson(const gpmap::GaussianProcess& gp) {
  return ParametersJson(gp.kernel().ParameterNames(), gp.kernel().GetParameters());
}

std::string SummaryJson(const gpmap::OptimizerSummary& summary,
                        const std::vector<std::string>& names) {
  std::ostringstream out;
  out << "{\"algorithm\":" << JsonString(summary.algorithm)
      << ",\"initial_cost\":" << JsonNumber(summary.initial_cost)
      << ",\"final_cost\":" << JsonNumber(summary.final_cost)
      << ",\"evaluations\":" << summary.evaluations
      << ",\"termination\":" << JsonString(summary.termination)
      << ",\"success\":" << (summary.IsSolutionUsable() ? "true" : "false") << ",\"at_bounds\":[";
  for (size_t i = 0; i < summary.at_bounds.size(); ++i) {
    const int index = summary.at_bounds[i];
    out << (i ? "," : "")
        << JsonString(index < static_cast<int>(names.size()) ? names[index]
                                                             : std::to_string(index));
  }
  out << "]}";
  return out.str();
}

gpmap::OptimizerOptions MakeOptimizerOptions(const Settings& settings, const Eigen::VectorXd& start,
                                             int probit_parameters, std::string* error) {
  gpmap::OptimizerOptions options;
  absl::StatusOr<gpmap::OptimizerAlgorithm> algorithm =
      gpmap::ParseOptimizerAlgorithm(settings.optimizer);
  if (!algorithm.ok()) {
    *error = std::string(algorithm.status().message());
    return options;
  }
  options.algorithm = *algorithm;
  // Bounds: GP hyperparameters within a factor e^7 (about 1000) of their start; alpha and beta
  // (the last probit_parameters entries) within generous fixed ranges.
  const int n = static_cast<int>(start.size());
  options.lower_bounds = start.array() - 7.0;
  options.upper_bounds = start.array() + 7.0;
  if (probit_parameters == 2) {
    options.lower_bounds[n - 2] = 1e-3;
    options.upper_bounds[n - 2] = 1e4;
    options.lower_bounds[n - 1] = -1e3;
    options.upper_bounds[n - 1] = 1e3;
  }
  options.max_evaluations = settings.max_evaluations;
  options.restarts = settings.restarts;
  return options;
}

bool WriteRows(const std::string& path, const gpmap::Prediction& prediction,
               const Eigen::VectorXd* probability) {
  std::ofstream out(path);
  if (!out) return false;
  out << std::setprecision(12);
  for (int i = 0; i < prediction.mean.size(); ++i) {
    out << prediction.mean[i] << "," << prediction.variance[i];
    if (probability) out << "," << (*probability)[i];
    out << "\n";
  }
  out.close();
  return static_cast<bool>(out);
}

int Fail(int code, const std::string& message) {
  std::cerr << "gpmap-gp: " << message << "\n";
  return code;
}

// The training and test CSV files and the kernel, as every command reads them.
struct Inputs {
  gpmap::Observations train{1}, test{1};
  std::unique_ptr<gpmap::Kernel> kernel;
};

// The error message, or "" on success.
std::string LoadInputs(const Settings& settings, Inputs* inputs) {
  auto train = gpmap::ReadObservationsCsvFile(settings.train, true);
  if (!train.ok()) return std::string(train.status().message());
  if (train->empty()) return settings.train + ": no training rows";
  auto test = gpmap::ReadObservationsCsvFile(settings.test, false, train->dimension());
  if (!test.ok()) return std::string(test.status().message());
  auto kernel = gpmap::ParseKernelSpec(settings.kernel, train->dimension());
  if (!kernel.ok()) return std::string(kernel.status().message());
  inputs->train = std::move(*train);
  inputs->test = std::move(*test);
  inputs->kernel = std::move(*kernel);
  return "";
}

bool WriteClassRows(const std::string& path, const gpmap::MulticlassPrediction& prediction) {
  std::ofstream out(path);
  if (!out) return false;
  out << std::setprecision(12);
  for (size_t q = 0; q < prediction.label.size(); ++q) {
    out << prediction.label[q];
    for (Eigen::Index c = 0; c < prediction.probability.rows(); ++c) {
      out << "," << prediction.probability(c, static_cast<Eigen::Index>(q));
    }
    out << "\n";
  }
  return static_cast<bool>(out);
}

// C binary Laplace classifiers (logistic), class against the rest, each learning its own kernel
// parameters by the Laplace evidence with a derivative-free search (--optimizer, default
// neldermead here).
int RunOneVersusRest(const Settings& settings, const gpmap::Kernel& kernel,
                     const Eigen::MatrixXd& train_points, const std::vector<int>& labels,
                     int classes, const Eigen::MatrixXd& test_points) {
  auto classifier = gpmap::OneVersusRestClassifier::Create(kernel, classes);
  if (!classifier.ok()) return Fail(kExitBadInput, std::string(classifier.status().message()));
  if (absl::Status status = classifier->Fit(train_points, labels); !status.ok()) {
    return Fail(kExitFailure, std::string(status.message()));
  }
  std::ostringstream json;
  json << "{\"command\":\"multiclass\",\"method\":\"one-vs-rest\",\"dimension\":"
       << train_points.rows() << ",\"train\":" << train_points.cols()
       << ",\"test\":" << test_points.cols() << ",\"classes\":" << classes;
  if (settings.optimize == "lml") {
    Settings search = settings;
    if (search.optimizer == "lbfgs") search.optimizer = "neldermead";
    std::string error;
    gpmap::OptimizerOptions optimizer =
        MakeOptimizerOptions(search, classifier->hyperparameters(), 0, &error);
    if (!error.empty()) return Fail(kExitBadInput, error);
    absl::StatusOr<std::vector<gpmap::OptimizerSummary>> summaries =
        classifier->LearnHyperparameters(optimizer);
    if (!summaries.ok()) return Fail(kExitBadInput, std::string(summaries.status().message()));
    json << ",\"optimizer\":[";
    const std::vector<std::string> names = kernel.ParameterNames();
    for (size_t c = 0; c < summaries->size(); ++c)
      json << (c ? "," : "") << SummaryJson((*summaries)[c], names);
    json << "]";
  } else if (settings.optimize != "none") {
    return Fail(kExitBadInput, "multiclass: --optimize must be none or lml");
  }
  absl::StatusOr<gpmap::MulticlassPrediction> prediction = classifier->Predict(test_points);
  if (!prediction.ok()) return Fail(kExitFailure, "prediction failed");
  if (!WriteClassRows(settings.out, *prediction))
    return Fail(kExitBadInput, "cannot write " + settings.out);
  json << ",\"log_marginal_likelihood\":"
       << JsonNumber(classifier->ApproximateLogMarginalLikelihood()) << ",\"hyperparameters\":"
       << ParametersJson(classifier->HyperparameterNames(), classifier->hyperparameters()) << "}";
  std::cout << json.str() << std::endl;
  return 0;
}

// Reid's multi-class GP (thesis 2.7.1): one kernel structure, its parameters learned per class.
// Multi-class inputs: points only, integer classes 0, 1, ... in the training targets.
struct MulticlassData {
  Eigen::MatrixXd train_points, test_points;
  std::vector<int> labels;
  int classes = 0;
};

// An error message, or "" once `data` is filled.
std::string ReadMulticlassData(const Settings& settings, const Inputs& inputs,
                               MulticlassData* data) {
  auto points_of = [](const gpmap::Observations& observations, const std::string& name,
                      Eigen::MatrixXd* points) -> std::string {
    points->resize(observations.dimension(), observations.size());
    for (int i = 0; i < observations.size(); ++i) {
      if (observations.is_segment(i))
        return name + ": multiclass takes point rows only (row " + std::to_string(i + 1) + ")";
      points->col(i) =
          Eigen::Map<const Eigen::VectorXd>(observations.start(i), observations.dimension());
    }
    return "";
  };
  if (std::string error = points_of(inputs.train, settings.train, &data->train_points);
      !error.empty())
    return error;
  if (std::string error = points_of(inputs.test, settings.test, &data->test_points); !error.empty())
    return error;
  const gpmap::Observations& train = inputs.train;
  data->labels.resize(train.size());
  for (int i = 0; i < train.size(); ++i) {
    const double target = train.target(i);
    if (!(target >= 0) || target != std::floor(target) || target > 1000) {
      return settings.train + ": multiclass needs integer classes 0, 1, ... (row " +
             std::to_string(i + 1) + " has " + std::to_string(target) + ")";
    }
    data->labels[i] = static_cast<int>(target);
    data->classes = std::max(data->classes, data->labels[i] + 1);
  }
  if (data->classes < 2) return settings.train + ": multiclass needs at least two classes";
  return "";
}

// multiclass --method reid: Reid's GP (thesis 2.7.1), its kernels by eq 2.80 if asked.
int RunReid(const Settings& settings, const Inputs& inputs, const MulticlassData& data) {
  gpmap::MulticlassCalibration calibration = gpmap::MulticlassCalibration::kLeaveOneOut;
  if (settings.calibration == "none") {
    calibration = gpmap::MulticlassCalibration::kNone;
  } else if (settings.calibration != "loo") {
    return Fail(kExitBadInput, "multiclass: --calibration must be loo or none");
  }
  auto gp = gpmap::MulticlassGaussianProcess::Create(*inputs.kernel, data.classes, calibration);
  if (!gp.ok()) return Fail(kExitBadInput, std::string(gp.status().message()));
  if (absl::Status status = gp->Fit(data.train_points, data.labels); !status.ok()) {
    return Fail(kExitFailure, std::string(status.message()));
  }
  std::ostringstream json;
  json << "{\"command\":\"multiclass\",\"dimension\":" << inputs.train.dimension()
       << ",\"train\":" << inputs.train.size() << ",\"test\":" << inputs.test.size()
       << ",\"classes\":" << data.classes;
  if (settings.optimize == "lml") {
    std::string error;
    gpmap::OptimizerOptions optimizer =
        MakeOptimizerOptions(settings, gp->hyperparameters(), 0, &error);
    if (!error.empty()) return Fail(kExitBadInput, error);
    absl::StatusOr<gpmap::OptimizerSummary> summary = gpmap::LearnHyperparameters(&*gp, optimizer);
    if (!summary.ok() || !summary->IsSolutionUsable()) {
      return Fail(kExitFailure, "optimisation failed: " +
                                    (summary.ok() ? summary->termination
                                                  : std::string(summary.status().message())));
    }
    json << ",\"optimizer\":" << SummaryJson(*summary, gp->HyperparameterNames());
  } else if (settings.optimize != "none") {
    return Fail(kExitBadInput, "multiclass: --optimize must be none or lml (eq 2.80)");
  }
  auto likelihood = gp->LogMarginalLikelihood();
  auto prediction = gp->Predict(data.test_points);
  if (!likelihood.ok() || !prediction.ok()) return Fail(kExitFailure, "prediction failed");
  if (!WriteClassRows(settings.out, *prediction))
    return Fail(kExitBadInput, "cannot write " + settings.out);
  json << ",\"log_marginal_likelihood\":" << JsonNumber(*likelihood)
       << ",\"calibration\":" << JsonString(settings.calibration)
       << ",\"softmax_scale\":" << JsonNumber(gp->softmax_scale()) << ",\"hyperparameters\":"
       << ParametersJson(gp->HyperparameterNames(), gp->hyperparameters()) << "}";
  std::cout << json.str() << std::endl;
  return 0;
}

int RunMulticlass(const Settings& settings) {
  Inputs inputs;
  if (std::string error = LoadInputs(settings, &inputs); !error.empty())
    return Fail(kExitBadInput, error);
  MulticlassData data;
  if (std::string error = ReadMulticlassData(settings, inputs, &data); !error.empty())
    return Fail(kExitBadInput, error);
  if (settings.multiclass_method == "one-vs-rest") {
    return RunOneVersusRest(settings, *inputs.kernel, data.train_points, data.labels, data.classes,
                            data.test_points);
  }
  if (settings.multiclass_method != "reid") {
    return Fail(kExitBadInput, "multiclass: --method must be reid or one-vs-rest");
  }
  return RunReid(settings, inputs, data);
}

// classify --method laplace: the Laplace classifier, its kernel by the evidence if asked.
int RunLaplace(const Settings& settings, Inputs& inputs, std::ostringstream& json) {
  const gpmap::Observations& train = inputs.train;
  const gpmap::Observations& test = inputs.test;
  std::unique_ptr<gpmap::Kernel>& kernel = inputs.kernel;
  gpmap::LaplaceOptions options;
  if (settings.likelihood == "logistic") {
    options.likelihood = gpmap::Likelihood::kLogistic;
  } else if (settings.likelihood != "probit") {
    return Fail(kExitBadInput, "--likelihood must be probit or logistic");
  }
  std::unique_ptr<gpmap::Kernel> base = std::move(kernel);
  std::string optimizer_json;
  if (settings.optimize == "lml") {
    // The Laplace evidence has no analytic gradient here: derivative-free methods only.
    std::string error;
    Eigen::VectorXd start = base->GetParameters();
    gpmap::OptimizerOptions optimizer = MakeOptimizerOptions(settings, start, 0, &error);
    if (!error.empty()) return Fail(kExitBadInput, error);
    if (absl::Status status = gpmap::CheckDerivativeFree(
            optimizer.algorithm, "--method laplace --optimize lml (the Laplace evidence)");
        !status.ok()) {
      return Fail(kExitBadInput, std::string(status.message()));
    }
    gpmap::LaplaceEvidenceObjective objective(*base, options, &train);
    const gpmap::OptimizerSummary summary = gpmap::Minimize(objective, start, optimizer);
    base->SetParameters(summary.x);
    optimizer_json = SummaryJson(summary, base->ParameterNames());
    if (!summary.IsSolutionUsable()) {
      std::cout << json.str() << ",\"optimizer\":" << optimizer_json << "}\n";
      return Fail(kExitFailure, "optimisation failed: " + summary.termination);
    }
  } else if (settings.optimize != "none") {
    return Fail(kExitBadInput, "--method laplace supports --optimize none or lml");
  }
  gpmap::LaplaceClassifier classifier(std::move(base), options);
  if (absl::Status status = classifier.Fit(train); !status.ok()) {
    return Fail(kExitFailure, std::string(status.message()));
  }
  const gpmap::Prediction latent = classifier.PredictLatent(test);
  const Eigen::VectorXd p = classifier.Probability(test);
  if (!WriteRows(settings.out, latent, &p))
    return Fail(kExitFailure, "cannot write " + settings.out);
  json << ",\"method\":\"laplace\",\"likelihood\":" << JsonString(settings.likelihood)
       << ",\"kernel\":" << JsonString(classifier.kernel().Describe())
       << ",\"log_marginal_likelihood\":"
       << JsonNumber(classifier.ApproximateLogMarginalLikelihood())
       << ",\"newton_iterations\":" << classifier.iterations();
  if (!optimizer_json.empty()) json << ",\"optimizer\":" << optimizer_json;
  std::cout << json.str() << ",\"out\":" << JsonString(settings.out) << "}\n";
  return 0;
}

// The GP's hyperparameters (and for classify alpha, beta) as --optimize says; the exit code if
// the settings are wrong. *optimizer_json gets the optimisers' summaries, *optimizer_ok whether
// their solutions are usable.
std::optional<int> Learn(const Settings& settings, bool classify, gpmap::GaussianProcess& gp,
                         gpmap::ProbitCalibration& calibration, std::vector<std::string>& names,
                         std::string* optimizer_json_out, bool* optimizer_ok_out) {
  std::string& optimizer_json = *optimizer_json_out;
  bool& optimizer_ok = *optimizer_ok_out;
  std::string error;
  if (settings.optimize == "lml") {
    // Kernel and noise by marginal likelihood (for classify, then alpha and beta by LOO-CV:
    // the two stages of the thesis's map).
    const gpmap::OptimizerOptions optimizer =
        MakeOptimizerOptions(settings, gp.GetHyperparameters(), 0, &error);
    if (!error.empty()) return Fail(kExitBadInput, error);
    gpmap::OptimizerSummary summary = gpmap::LearnByMarginalLikelihood(&gp, optimizer);
    optimizer_ok = summary.IsSolutionUsable();
    optimizer_json = SummaryJson(summary, names);
    if (classify && optimizer_ok) {
      Eigen::Vector2d start(calibration.alpha, calibration.beta);
      gpmap::OptimizerOptions probit = MakeOptimizerOptions(settings, start, 2, &error);
      if (probit.algorithm == gpmap::OptimizerAlgorithm::kSimulatedAnnealing) {
        probit.algorithm = gpmap::OptimizerAlgorithm::kLbfgs;
      }
      summary = gpmap::LearnByLeaveOneOut(&gp, &calibration, probit, true);
      optimizer_ok = summary.IsSolutionUsable();
      optimizer_json += ",\"probit_optimizer\":" + SummaryJson(summary, {"alpha", "beta"});
    }
  } else if (settings.optimize == "loo") {
    if (classify) {
      Eigen::VectorXd start(gp.num_hyperparameters() + 2);
      start << gp.GetHyperparameters(), calibration.alpha, calibration.beta;
      const gpmap::OptimizerOptions optimizer = MakeOptimizerOptions(settings, start, 2, &error);
      if (!error.empty()) return Fail(kExitBadInput, error);
      names.push_back("alpha");
      names.push_back("beta");
      const gpmap::OptimizerSummary summary =
          gpmap::LearnByLeaveOneOut(&gp, &calibration, optimizer, false);
      optimizer_ok = summary.IsSolutionUsable();
      optimizer_json = SummaryJson(summary, names);
    } else {
      const gpmap::OptimizerOptions optimizer =
          MakeOptimizerOptions(settings, gp.GetHyperparameters(), 0, &error);
      if (!error.empty()) return Fail(kExitBadInput, error);
      gpmap::GaussianLeaveOneOutObjective objective(&gp);
      const gpmap::OptimizerSummary summary =
          gpmap::Minimize(objective, gp.GetHyperparameters(), optimizer);
      optimizer_ok = summary.IsSolutionUsable();
      optimizer_json = SummaryJson(summary, names);
    }
  } else if (settings.optimize != "none") {
    return Fail(kExitBadInput, "--optimize must be none, lml or loo");
  }

  return std::nullopt;
}

int Run(const std::string& command, const Settings& settings) {
  Inputs inputs;
  if (std::string error = LoadInputs(settings, &inputs); !error.empty())
    return Fail(kExitBadInput, error);
  const int dimension = inputs.train.dimension();
  const gpmap::Observations& train = inputs.train;
  const gpmap::Observations& test = inputs.test;
  std::unique_ptr<gpmap::Kernel>& kernel = inputs.kernel;
  if (!(settings.noise >= 0) || !std::isfinite(settings.noise)) {
    return Fail(kExitBadInput, "--noise must be a finite variance >= 0");
  }
  const bool classify = command == "classify";
  if (classify) {
    for (int i = 0; i < train.size(); ++i) {
      if (train.target(i) != 1.0 && train.target(i) != -1.0) {
        return Fail(kExitBadInput, settings.train + ": classify needs targets -1 or +1 (row " +
                                       std::to_string(i + 1) + " of the data has " +
                                       std::to_string(train.target(i)) + ")");
      }
    }
  }

  std::ostringstream json;
  json << "{\"command\":" << JsonString(command) << ",\"dimension\":" << dimension
       << ",\"train\":" << train.size() << ",\"test\":" << test.size();

  if (classify && settings.method == "laplace") return RunLaplace(settings, inputs, json);
  if (classify && settings.method != "plsc")
    return Fail(kExitBadInput, "--method must be plsc or laplace");

  gpmap::GaussianProcessOptions options;
  options.noise_variance = settings.noise;
  gpmap::GaussianProcess gp(std::move(kernel), options,
                            std::make_unique<gpmap::ConstantMean>(settings.mean));
  if (absl::Status status = gp.Fit(train); !status.ok()) {
    return Fail(kExitFailure, std::string(status.message()));
  }
  std::vector<std::string> names = gp.kernel().ParameterNames();
  names.push_back("noise");
  gpmap::ProbitCalibration calibration{settings.alpha, settings.beta};
  std::string optimizer_json;
  bool optimizer_ok = true;
  if (std::optional<int> exit_code =
          Learn(settings, classify, gp, calibration, names, &optimizer_json, &optimizer_ok)) {
    return *exit_code;
  }
  const gpmap::Prediction prediction = gp.Predict(test);
  Eigen::VectorXd p;
  if (classify) p = gpmap::ProbitProbability(prediction, calibration);
  if (!WriteRows(settings.out, prediction, classify ? &p : nullptr)) {
    return Fail(kExitFailure, "cannot write " + settings.out);
  }
  json << ",\"kernel\":" << JsonString(gp.kernel().Describe())
       << ",\"noise_variance\":" << JsonNumber(gp.noise_variance())
       << ",\"hyperparameters\":" << HyperparametersJson(gp)
       << ",\"log_marginal_likelihood\":" << JsonNumber(gp.LogMarginalLikelihood());
  if (classify) {
    json << ",\"method\":\"plsc\",\"alpha\":" << JsonNumber(calibration.alpha)
         << ",\"beta\":" << JsonNumber(calibration.beta) << ",\"loo_log_probability\":"
         << JsonNumber(gpmap::LeaveOneOutLogProbability(gp, calibration, nullptr));
  } else {
    json << ",\"loo_log_probability\":"
         << JsonNumber(gpmap::GaussianLeaveOneOutLogProbability(gp, nullptr));
  }
  if (gp.last_factorization().jitter > 0) {
    json << ",\"jitter\":" << JsonNumber(gp.last_factorization().jitter);
  }
  if (!optimizer_json.empty()) json << ",\"optimizer\":" << optimizer_json;
  std::cout << json.str() << ",\"out\":" << JsonString(settings.out) << "}\n";
  if (!optimizer_ok) return Fail(kExitFailure, "optimisation did not succeed (see the summary)");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "gpmap-gp: Gaussian-process regression and classification over point and segment "
      "observations.\nTraining rows: point,x[,y[,z]],target or segment,x0[,y0..],x1[,y1..],target "
      "(a segment's target is the mean of the function along it). Test rows: the same without "
      "the target."};
  app.require_subcommand(1);
  Settings settings;
  auto add_common = [&](CLI::App* sub) {
    sub->add_option(
           "--kernel", settings.kernel,
           "kernel expression, e.g. 'matern3(ell=1.15,sf2=2.31)+matern3(ell=1.72,sf2=1.44)'; "
           "names linear, matern1, matern3, matern5, nn, poly, rq, se, sparse; + and *; "
           "ell=[a,b] for ARD")
        ->capture_default_str();
    sub->add_option("--noise", settings.noise, "noise variance")->capture_default_str();
    sub->add_option("--mean", settings.mean, "constant prior mean")->capture_default_str();
    sub->add_option("--train", settings.train, "training CSV")->required();
    sub->add_option("--test", settings.test, "test CSV")->required();
    sub->add_option("--out", settings.out, "output CSV, one row per test row")->required();
    sub->add_option("--optimize", settings.optimize,
                    "learn hyperparameters: none, lml (marginal likelihood) or loo (leave-one-out)")
        ->capture_default_str();
    sub->add_option(
           "--optimizer", settings.optimizer,
           "one of " +
               gpmap::EnumChoices<gpmap::OptimizerAlgorithm>(gpmap::kOptimizerAlgorithmNames) +
               " (sa: annealing, then lbfgs)")
        ->capture_default_str();
    sub->add_option("--max-evaluations", settings.max_evaluations, "objective evaluation budget")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    sub->add_option("--restarts", settings.restarts, "extra random restarts of the local search")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
  };
  CLI::App* regress = app.add_subcommand("regress", "GP regression: writes mean,variance");
  add_common(regress);
  CLI::App* classify = app.add_subcommand(
      "classify", "binary classification of targets -1/+1: writes mean,variance,p");
  add_common(classify);
  classify->add_option("--method", settings.method, "plsc (probit least squares) or laplace")
      ->capture_default_str();
  classify->add_option("--likelihood", settings.likelihood, "laplace: probit or logistic")
      ->capture_default_str();
  classify
      ->add_option("--alpha", settings.alpha, "plsc: probit scale (start value when optimising)")
      ->capture_default_str();
  classify->add_option("--beta", settings.beta, "plsc: probit shift (start value when optimising)")
      ->capture_default_str();
  CLI::App* multiclass = app.add_subcommand(
      "multiclass",
      "Reid's multi-class GP (thesis 2.7.1), integer classes: writes label,p_0,...,p_{C-1}");
  add_common(multiclass);
  multiclass
      ->add_option(
          "--method", settings.multiclass_method,
          "reid: Reid's multi-class GP (default); one-vs-rest: C binary Laplace classifiers")
      ->check(CLI::IsMember({"reid", "one-vs-rest"}));
  multiclass
      ->add_option("--calibration", settings.calibration,
                   "loo: softmax temperature by the leave-one-out log-likelihood (default); none: "
                   "eq 2.78 as the thesis writes it")
      ->check(CLI::IsMember({"loo", "none"}));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kExitBadInput;
  }
  if (multiclass->parsed()) return RunMulticlass(settings);
  return Run(regress->parsed() ? "regress" : "classify", settings);
}
