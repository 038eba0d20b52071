#include "gpmap/gp/kernel_spec.h"

#include <cctype>
#include <charconv>
#include <cmath>
#include <map>
#include <string>
#include <vector>

namespace gpmap {
namespace {

class Parser {
 public:
  Parser(std::string_view text, int dimension) : text_(text), dimension_(dimension) {}

  absl::StatusOr<std::unique_ptr<Kernel>> Parse() {
    auto kernel = Expression();
    if (!kernel.ok()) return kernel;
    SkipSpace();
    if (position_ != text_.size())
      return Error("unexpected '" + std::string(1, text_[position_]) + "'");
    return kernel;
  }

 private:
  absl::Status Error(const std::string& message) const {
    return absl::InvalidArgumentError("kernel spec \"" + std::string(text_) + "\" at column " +
                                      std::to_string(position_ + 1) + ": " + message);
  }

  void SkipSpace() {
    while (position_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[position_])))
      ++position_;
  }

  bool Accept(char c) {
    SkipSpace();
    if (position_ < text_.size() && text_[position_] == c) {
      ++position_;
      return true;
    }
    return false;
  }

  // A run of letters and digits (possibly empty) after any spaces.
  std::string Identifier() {
    SkipSpace();
    const size_t start = position_;
    while (position_ < text_.size() && std::isalnum(static_cast<unsigned char>(text_[position_])))
      ++position_;
    return std::string(text_.substr(start, position_ - start));
  }

  absl::StatusOr<std::unique_ptr<Kernel>> Expression() {
    auto left = Product();
    if (!left.ok()) return left;
    std::unique_ptr<Kernel> result = std::move(*left);
    while (Accept('+')) {
      auto right = Product();
      if (!right.ok()) return right;
      result = MakeSum(std::move(result), std::move(*right));
    }
    return result;
  }

  absl::StatusOr<std::unique_ptr<Kernel>> Product() {
    auto left = Factor();
    if (!left.ok()) return left;
    std::unique_ptr<Kernel> result = std::move(*left);
    while (Accept('*')) {
      auto right = Factor();
      if (!right.ok()) return right;
      result = MakeProduct(std::move(result), std::move(*right));
    }
    return result;
  }

  absl::StatusOr<double> Number() {
    SkipSpace();
    const char* begin = text_.data() + position_;
    const char* end = text_.data() + text_.size();
    double value = 0.0;
    const auto [pointer, error] = std::from_chars(begin, end, value);
    if (error != std::errc() || !std::isfinite(value)) return Error("expected a number");
    position_ += pointer - begin;
    return value;
  }

  absl::StatusOr<std::unique_ptr<Kernel>> Factor() {
    if (Accept('(')) {
      auto inner = Expression();
      if (!inner.ok()) return inner;
      if (!Accept(')')) return Error("expected ')'");
      return inner;
    }
    const std::string name = Identifier();
    if (name.empty()) return Error("expected a kernel name");
    if (!Accept('(')) return Error("expected '(' after " + name);
    std::map<std::string, std::vector<double>> arguments;
    if (!Accept(')')) {
      do {
        const std::string key = Identifier();
        if (key.empty()) return Error("expected a parameter name");
        if (!Accept('=')) return Error("expected '=' after " + key);
        std::vector<double> values;
        if (Accept('[')) {
          do {
            auto value = Number();
            if (!value.ok()) return value.status();
            values.push_back(*value);
          } while (Accept(','));
          if (!Accept(']')) return Error("expected ']'");
        } else {
          auto value = Number();
          if (!value.ok()) return value.status();
          values.push_back(*value);
        }
        if (arguments.count(key)) return Error("parameter " + key + " given twice");
        arguments[key] = std::move(values);
      } while (Accept(','));
      if (!Accept(')')) return Error("expected ')' or ','");
    }
    return Build(name, arguments);
  }

  absl::StatusOr<LengthScale> BuildLengthScale(
      std::map<std::string, std::vector<double>>& arguments) {
    if (arguments.count("L")) {
      if (arguments.count("ell")) return Error("give either ell or L, not both");
      const std::vector<double> values = arguments["L"];
      arguments.erase("L");
      if (static_cast<int>(values.size()) != dimension_ * (dimension_ + 1) / 2) {
        return Error("L needs " + std::to_string(dimension_ * (dimension_ + 1) / 2) +
                     " values (lower triangle, row by row) in dimension " +
                     std::to_string(dimension_));
      }
      Eigen::MatrixXd factor = Eigen::MatrixXd::Zero(dimension_, dimension_);
      int k = 0;
      for (int i = 0; i < dimension_; ++i) {
        for (int j = 0; j <= i; ++j) factor(i, j) = values[k++];
        if (!(factor(i, i) > 0)) return Error("the diagonal of L must be positive");
      }
      return LengthScale::Full(factor);
    }
    std::vector<double> ell = {1.0};
    if (arguments.count("ell")) {
      ell = arguments["ell"];
      arguments.erase("ell");
    }
    for (double value : ell) {
      if (!(value > 0)) return Error("ell must be positive");
    }
    if (ell.size() == 1) return LengthScale::Isotropic(dimension_, ell[0]);
    if (static_cast<int>(ell.size()) != dimension_) {
      return Error("ell has " + std::to_string(ell.size()) +
                   " values; ARD needs one per dimension (" + std::to_string(dimension_) + ")");
    }
    return LengthScale::Ard(Eigen::Map<const Eigen::VectorXd>(ell.data(), ell.size()));
  }

  absl::StatusOr<double> Scalar(std::map<std::string, std::vector<double>>& arguments,
                                const std::string& key, double fallback, bool positive) {
    if (!arguments.count(key)) return fallback;
    const std::vector<double> values = arguments[key];
    arguments.erase(key);
    if (values.size() != 1) return Error(key + " takes one number");
    if (positive && !(values[0] > 0)) return Error(key + " must be positive");
    return values[0];
  }

  absl::StatusOr<std::unique_ptr<Kernel>> Build(
      const std::string& name, std::map<std::string, std::vector<double>> arguments) {
    static const std::map<std::string, StationaryKernel::Profile> kStationary = {
        {"matern1", StationaryKernel::Profile::kMatern1},
        {"matern3", StationaryKernel::Profile::kMatern3},
        {"matern5", StationaryKernel::Profile::kMatern5},
        {"se", StationaryKernel::Profile::kSquaredExponential},
        {"rq", StationaryKernel::Profile::kRationalQuadratic},
        {"sparse", StationaryKernel::Profile::kSparse}};
    static const std::map<std::string, DotProductKernel::Form> kDotProduct = {
        {"linear", DotProductKernel::Form::kLinear},
        {"poly", DotProductKernel::Form::kPolynomial},
        {"nn", DotProductKernel::Form::kNeuralNetwork}};
    auto scale = BuildLengthScale(arguments);
    if (!scale.ok()) return scale.status();
    auto sf2 = Scalar(arguments, "sf2", 1.0, true);
    if (!sf2.ok()) return sf2.status();
    std::unique_ptr<Kernel> kernel;
    if (auto it = kStationary.find(name); it != kStationary.end()) {
      double alpha = 1.0;
      if (it->second == StationaryKernel::Profile::kRationalQuadratic) {
        auto value = Scalar(arguments, "alpha", 1.0, true);
        if (!value.ok()) return value.status();
        alpha = *value;
      }
      kernel = std::make_unique<StationaryKernel>(it->second, *sf2, *scale, alpha);
    } else if (auto form = kDotProduct.find(name); form != kDotProduct.end()) {
      int degree = 2;
      double sb2 = 1.0;
      if (form->second == DotProductKernel::Form::kPolynomial) {
        auto value = Scalar(arguments, "degree", 2.0, true);
        if (!value.ok()) return value.status();
        if (*value != std::floor(*value)) return Error("degree must be a positive integer");
        degree = static_cast<int>(*value);
      }
      if (form->second == DotProductKernel::Form::kNeuralNetwork) {
        auto value = Scalar(arguments, "sb2", 1.0, true);
        if (!value.ok()) return value.status();
        sb2 = *value;
      }
      kernel = std::make_unique<DotProductKernel>(form->second, *sf2, *scale, degree, sb2);
    } else {
      return Error("unknown kernel '" + name +
                   "' (known: linear, matern1, matern3, matern5, nn, poly, rq, se, sparse)");
    }
    if (!arguments.empty()) {
      return Error("parameter '" + arguments.begin()->first + "' does not apply to " + name);
    }
    return kernel;
  }

  std::string_view text_;
  int dimension_;
  size_t position_ = 0;
};

}  // namespace

absl::StatusOr<std::unique_ptr<Kernel>> ParseKernelSpec(std::string_view text, int dimension) {
  if (dimension < 1 || dimension > 16) return absl::InvalidArgumentError("dimension must be 1..16");
  return Parser(text, dimension).Parse();
}

}  // namespace gpmap
