// Sums and products of kernels.
#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

#include "gpmap/gp/kernel.h"

namespace gpmap {

CompositeKernel::CompositeKernel(Operation operation, std::vector<std::unique_ptr<Kernel>> terms)
    : Kernel(terms.empty() ? 0 : terms.front()->dimension()),
      operation_(operation),
      terms_(std::move(terms)) {
  assert(!terms_.empty());
  offsets_.push_back(0);
  for (const auto& term : terms_) {
    assert(term->dimension() == dimension());
    offsets_.push_back(offsets_.back() + term->num_parameters());
  }
}

Eigen::VectorXd CompositeKernel::GetParameters() const {
  Eigen::VectorXd parameters(num_parameters());
  for (int i = 0; i < num_terms(); ++i) {
    parameters.segment(offsets_[i], terms_[i]->num_parameters()) = terms_[i]->GetParameters();
  }
  return parameters;
}

void CompositeKernel::SetParameters(const Eigen::VectorXd& parameters) {
  assert(parameters.size() == num_parameters());
  for (int i = 0; i < num_terms(); ++i) {
    terms_[i]->SetParameters(parameters.segment(offsets_[i], terms_[i]->num_parameters()));
  }
}

std::vector<std::string> CompositeKernel::ParameterNames() const {
  std::vector<std::string> names;
  for (int i = 0; i < num_terms(); ++i) {
    for (const auto& name : terms_[i]->ParameterNames()) {
      names.push_back(std::to_string(i) + "." + name);
    }
  }
  return names;
}

double CompositeKernel::Evaluate(const double* a, const double* b) const {
  double value = operation_ == Operation::kSum ? 0.0 : 1.0;
  for (const auto& term : terms_) {
    const double k = term->Evaluate(a, b);
    value = operation_ == Operation::kSum ? value + k : value * k;
  }
  return value;
}

double CompositeKernel::EvaluateWithGradient(const double* a, const double* b,
                                             double* gradient) const {
  if (operation_ == Operation::kSum) {
    double value = 0.0;
    for (int i = 0; i < num_terms(); ++i) {
      value += terms_[i]->EvaluateWithGradient(a, b, gradient + offsets_[i]);
    }
    return value;
  }
  // Product: d(prod k_j)/dtheta_i = (prod_{j != i} k_j) dk_i/dtheta_i. Products of the other
  // terms are formed without dividing, so a zero factor (sparse kernel) is handled.
  const int n = num_terms();
  double values[32];
  assert(n <= 32);
  for (int i = 0; i < n; ++i)
    values[i] = terms_[i]->EvaluateWithGradient(a, b, gradient + offsets_[i]);
  double value = 1.0;
  for (int i = 0; i < n; ++i) value *= values[i];
  for (int i = 0; i < n; ++i) {
    double others = 1.0;
    for (int j = 0; j < n; ++j) {
      if (j != i) others *= values[j];
    }
    for (int p = offsets_[i]; p < offsets_[i + 1]; ++p) gradient[p] *= others;
  }
  return value;
}

bool CompositeKernel::HasInputGradient() const {
  return std::all_of(terms_.begin(), terms_.end(),
                     [](const std::unique_ptr<Kernel>& term) { return term->HasInputGradient(); });
}

void CompositeKernel::InputGradient(const double* a, const double* b, double* gradient) const {
  const int d = dimension();
  assert(d <= 16);
  std::fill(gradient, gradient + d, 0.0);
  double term_gradient[16];
  if (operation_ == Operation::kSum) {
    for (const std::unique_ptr<Kernel>& term : terms_) {
      term->InputGradient(a, b, term_gradient);
      for (int k = 0; k < d; ++k) gradient[k] += term_gradient[k];
    }
    return;
  }
  // Product rule, again without dividing by a term that may be zero.
  const int n = num_terms();
  double values[32];
  assert(n <= 32);
  for (int i = 0; i < n; ++i) values[i] = terms_[i]->Evaluate(a, b);
  for (int i = 0; i < n; ++i) {
    double others = 1.0;
    for (int j = 0; j < n; ++j) {
      if (j != i) others *= values[j];
    }
    terms_[i]->InputGradient(a, b, term_gradient);
    for (int k = 0; k < d; ++k) gradient[k] += others * term_gradient[k];
  }
}

void CompositeKernel::AddWeightedInputGradients(const double* x,
                                                const Eigen::Ref<const Eigen::MatrixXd>& points,
                                                const double* w1, const double* w2, double* sum1,
                                                double* sum2) const {
  if (operation_ == Operation::kProduct) {
    Kernel::AddWeightedInputGradients(x, points, w1, w2, sum1, sum2);
    return;
  }
  for (const std::unique_ptr<Kernel>& term : terms_)
    term->AddWeightedInputGradients(x, points, w1, w2, sum1, sum2);
}

void CompositeKernel::AddBlock(const Eigen::Ref<const Eigen::MatrixXd>& a,
                               const Eigen::Ref<const Eigen::MatrixXd>& b,
                               Eigen::Ref<Eigen::MatrixXd> out) const {
  if (operation_ == Operation::kProduct) {
    Kernel::AddBlock(a, b, out);
    return;
  }
  for (const auto& term : terms_) term->AddBlock(a, b, out);
}

bool CompositeKernel::HasWeightedParameterGradients() const {
  return operation_ == Operation::kSum &&
         std::all_of(terms_.begin(), terms_.end(), [](const std::unique_ptr<Kernel>& term) {
           return term->HasWeightedParameterGradients();
         });
}

void CompositeKernel::AddWeightedParameterGradients(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                                    const Eigen::Ref<const Eigen::MatrixXd>& b,
                                                    const Eigen::Ref<const Eigen::MatrixXd>& w,
                                                    double* gradient) const {
  if (!HasWeightedParameterGradients()) return;
  for (int i = 0; i < num_terms(); ++i)
    terms_[i]->AddWeightedParameterGradients(a, b, w, gradient + offsets_[i]);
}

double CompositeKernel::CharacteristicLength() const {
  double shortest = std::numeric_limits<double>::infinity();
  for (const auto& term : terms_) shortest = std::min(shortest, term->CharacteristicLength());
  return shortest;
}

double CompositeKernel::NegligibleDistance() const {
  // A product is negligible where one factor is, provided every factor is bounded by its value
  // at zero distance, which holds for the decaying (stationary) kernels: all must be finite.
  double largest = 0.0;
  double smallest = std::numeric_limits<double>::infinity();
  for (const auto& term : terms_) {
    largest = std::max(largest, term->NegligibleDistance());
    smallest = std::min(smallest, term->NegligibleDistance());
  }
  if (operation_ == Operation::kSum) return largest;
  return std::isfinite(largest) ? smallest : std::numeric_limits<double>::infinity();
}

std::unique_ptr<Kernel> CompositeKernel::Clone() const {
  std::vector<std::unique_ptr<Kernel>> copies;
  for (const auto& term : terms_) copies.push_back(term->Clone());
  return std::make_unique<CompositeKernel>(operation_, std::move(copies));
}

std::string CompositeKernel::Describe() const {
  std::string text;
  const char* separator = operation_ == Operation::kSum ? "+" : "*";
  for (int i = 0; i < num_terms(); ++i) {
    if (i) text += separator;
    const auto* inner = dynamic_cast<const CompositeKernel*>(terms_[i].get());
    const bool parenthesise =
        inner && operation_ == Operation::kProduct && inner->operation() == Operation::kSum;
    text += parenthesise ? "(" + terms_[i]->Describe() + ")" : terms_[i]->Describe();
  }
  return text;
}

namespace {
std::unique_ptr<Kernel> Combine(CompositeKernel::Operation operation, std::unique_ptr<Kernel> a,
                                std::unique_ptr<Kernel> b) {
  std::vector<std::unique_ptr<Kernel>> terms;
  terms.push_back(std::move(a));
  terms.push_back(std::move(b));
  return std::make_unique<CompositeKernel>(operation, std::move(terms));
}
}  // namespace

std::unique_ptr<Kernel> MakeSum(std::unique_ptr<Kernel> a, std::unique_ptr<Kernel> b) {
  return Combine(CompositeKernel::Operation::kSum, std::move(a), std::move(b));
}
std::unique_ptr<Kernel> MakeProduct(std::unique_ptr<Kernel> a, std::unique_ptr<Kernel> b) {
  return Combine(CompositeKernel::Operation::kProduct, std::move(a), std::move(b));
}

}  // namespace gpmap
