// Covariance functions (thesis section 2.4 and appendix B) with analytic gradients.
//
// A Kernel maps two points of a fixed dimension to their prior covariance. Every kernel exposes
// its hyperparameters as one vector in log space where they must be positive (sf2, ell, alpha,
// ...), so an optimiser can move them freely; gradients are with respect to those same values.
// Parameter conventions follow GPML/scikit-learn: `ell` is a length in distance units, `sf2` the
// signal variance (for example Matern 3 is sf2 (1 + sqrt(3) r / ell) exp(-sqrt(3) r / ell)).
//
// Ownership: composite kernels own their terms. Thread-safety: const methods may be called from
// many threads at once; SetParameters() must not race with anything.
#ifndef GPMAP_GP_KERNEL_H_
#define GPMAP_GP_KERNEL_H_

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "gpmap/gp/length_scale.h"

namespace gpmap {

class Kernel {
 public:
  explicit Kernel(int dimension) : dimension_(dimension) {}
  virtual ~Kernel() = default;

  int dimension() const { return dimension_; }

  virtual int num_parameters() const = 0;
  // Hyperparameters in the optimiser's space (log of positive values).
  virtual Eigen::VectorXd GetParameters() const = 0;
  // `parameters.size()` must equal num_parameters() (checked).
  virtual void SetParameters(const Eigen::VectorXd& parameters) = 0;
  virtual std::vector<std::string> ParameterNames() const = 0;

  // k(a, b) for points of dimension() coordinates.
  virtual double Evaluate(const double* a, const double* b) const = 0;
  // Returns k(a, b) and writes dk/dtheta for every parameter into gradient[0..num_parameters).
  virtual double EvaluateWithGradient(const double* a, const double* b, double* gradient) const = 0;

  // Whether InputGradient() is available: stationary kernels, the linear and polynomial
  // kernels, and sums and products of kernels that have it.
  virtual bool HasInputGradient() const { return false; }
  // dk(a, b)/da into gradient[0..dimension()) (the gradient in the first argument; in the
  // second it is the same by symmetry). Kernels without it write NaN.
  virtual void InputGradient(const double* a, const double* b, double* gradient) const;
  // For a point x and the points b_i (the columns of `points`, dimension() rows): adds
  // sum_i w1_i dk(x, b_i)/dx to sum1[0..dimension()) and sum_i w2_i dk(x, b_i)/dx to sum2 —
  // what a GP's mean and variance gradients need (w1 = K^-1 y, w2 = K^-1 k). The default loops
  // over InputGradient(); stationary kernels and sums override it with one pass and no call per
  // point.
  virtual void AddWeightedInputGradients(const double* x,
                                         const Eigen::Ref<const Eigen::MatrixXd>& points,
                                         const double* w1, const double* w2, double* sum1,
                                         double* sum2) const;

  // Adds k(a_i, b_j) to out(i, j) for points stored as the columns of `a` and `b`
  // (dimension() rows each). The default loops over Evaluate(); stationary kernels and sums
  // override it with vectorised array code. Thread-safe; `out` must not be shared.
  virtual void AddBlock(const Eigen::Ref<const Eigen::MatrixXd>& a,
                        const Eigen::Ref<const Eigen::MatrixXd>& b,
                        Eigen::Ref<Eigen::MatrixXd> out) const;

  // Whether AddWeightedParameterGradients() is available: stationary kernels with isotropic or
  // ARD length scales, and sums of kernels that have it.
  virtual bool HasWeightedParameterGradients() const { return false; }
  // For points stored as the columns of `a` and `b` (dimension() rows each) and weights w
  // (a.cols() x b.cols()): adds sum_ij w(i, j) dk(a_i, b_j)/dtheta_p to gradient[p] for every
  // parameter p — the trace tr(W dK/dtheta) of a marginal likelihood's gradient, in vectorised
  // blocks instead of a call per pair. Only for kernels with HasWeightedParameterGradients()
  // (others add nothing). Thread-safe.
  virtual void AddWeightedParameterGradients(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                             const Eigen::Ref<const Eigen::MatrixXd>& b,
                                             const Eigen::Ref<const Eigen::MatrixXd>& w,
                                             double* gradient) const;

  // The length over which the kernel varies (its shortest length scale), used to choose
  // quadrature orders for line observations. Infinity for kernels without one.
  virtual double CharacteristicLength() const = 0;

  // A Euclidean distance beyond which |k(a, b)| < 1e-17 k(a, a), i.e. below the rounding of the
  // prior variance; covariances of observations farther apart than this are exactly 0 in
  // assembled matrices. Infinity for kernels that do not decay.
  virtual double NegligibleDistance() const;

  virtual std::unique_ptr<Kernel> Clone() const = 0;
  // A kernel expression that ParseKernelSpec() reads back, e.g. "matern3(ell=1.15,sf2=2.31)".
  virtual std::string Describe() const = 0;

 private:
  int dimension_;
};

// Stationary kernels k = sf2 * g(r^2) with r^2 = (a-b)^T M (a-b) from a LengthScale.
class StationaryKernel : public Kernel {
 public:
  enum class Profile {
    kMatern1,             // g = exp(-r)
    kMatern3,             // g = (1 + sqrt(3) r) exp(-sqrt(3) r)
    kMatern5,             // g = (1 + sqrt(5) r + 5 r^2 / 3) exp(-sqrt(5) r)
    kSquaredExponential,  // g = exp(-r^2 / 2)
    kRationalQuadratic,   // g = (1 + r^2 / (2 alpha))^-alpha, extra parameter log alpha
    kSparse,              // Melkumyan & Ramos 2009: zero for r >= 1, see Profile()
  };

  // `alpha` is read only for kRationalQuadratic.
  StationaryKernel(Profile profile, double sf2, LengthScale length_scale, double alpha = 1.0);

  Profile profile() const { return profile_; }
  double sf2() const { return sf2_; }
  double alpha() const { return alpha_; }
  const LengthScale& length_scale() const { return length_scale_; }

  // g(r^2) and dg/d(r^2).
  double EvaluateProfile(double r2, double* derivative) const;
  // out += sf2 * g(r2), elementwise.
  void AddProfile(const Eigen::ArrayXXd& r2, Eigen::Ref<Eigen::MatrixXd> out) const;

  int num_parameters() const override;
  Eigen::VectorXd GetParameters() const override;
  void SetParameters(const Eigen::VectorXd& parameters) override;
  std::vector<std::string> ParameterNames() const override;
  double Evaluate(const double* a, const double* b) const override;
  double EvaluateWithGradient(const double* a, const double* b, double* gradient) const override;
  // sf2 g'(r^2) 2 M (a - b).
  bool HasInputGradient() const override { return true; }
  void InputGradient(const double* a, const double* b, double* gradient) const override;
  // The metric applied once to the weighted sum of differences (it is linear).
  void AddWeightedInputGradients(const double* x, const Eigen::Ref<const Eigen::MatrixXd>& points,
                                 const double* w1, const double* w2, double* sum1,
                                 double* sum2) const override;
  void AddBlock(const Eigen::Ref<const Eigen::MatrixXd>& a,
                const Eigen::Ref<const Eigen::MatrixXd>& b,
                Eigen::Ref<Eigen::MatrixXd> out) const override;
  // Isotropic and ARD length scales (a full metric's gradient needs every difference vector).
  bool HasWeightedParameterGradients() const override {
    return length_scale_.kind() != LengthScale::Kind::kFull;
  }
  void AddWeightedParameterGradients(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                     const Eigen::Ref<const Eigen::MatrixXd>& b,
                                     const Eigen::Ref<const Eigen::MatrixXd>& w,
                                     double* gradient) const override;
  double CharacteristicLength() const override { return length_scale_.ShortestLength(); }
  double NegligibleDistance() const override;
  std::unique_ptr<Kernel> Clone() const override;
  std::string Describe() const override;

 private:
  Profile profile_;
  double sf2_;
  LengthScale length_scale_;
  double alpha_;
};

// Kernels on inner products q(a, b) = a^T M b (M from a LengthScale; thesis B.1, B.5, B.6):
//   linear      k = sf2 + q(a, b)
//   polynomial  k = (sf2 + q(a, b))^degree          (degree a fixed positive integer)
//   neural net  k = sf2 asin(2 Q(a,b) / sqrt((1 + 2 Q(a,a)) (1 + 2 Q(b,b)))),
//               Q(a, b) = sb2 + q(a, b)  (sb2: variance of the bias input, the "1" of x~)
class DotProductKernel : public Kernel {
 public:
  enum class Form { kLinear, kPolynomial, kNeuralNetwork };

  DotProductKernel(Form form, double sf2, LengthScale length_scale, int degree = 2,
                   double sb2 = 1.0);

  Form form() const { return form_; }

  int num_parameters() const override;
  Eigen::VectorXd GetParameters() const override;
  void SetParameters(const Eigen::VectorXd& parameters) override;
  std::vector<std::string> ParameterNames() const override;
  double Evaluate(const double* a, const double* b) const override;
  double EvaluateWithGradient(const double* a, const double* b, double* gradient) const override;
  // Linear and polynomial only (the neural-network kernel has none).
  bool HasInputGradient() const override { return form_ != Form::kNeuralNetwork; }
  void InputGradient(const double* a, const double* b, double* gradient) const override;
  double CharacteristicLength() const override;
  std::unique_ptr<Kernel> Clone() const override;
  std::string Describe() const override;

 private:
  Form form_;
  double sf2_;
  LengthScale length_scale_;
  int degree_;
  double sb2_;
};

// Sum or product of kernels of one dimension (thesis section 2.4: both stay valid kernels).
// Parameters are the terms' parameters, concatenated in order.
class CompositeKernel : public Kernel {
 public:
  enum class Operation { kSum, kProduct };

  // Checks: at least one term, all of the same dimension.
  CompositeKernel(Operation operation, std::vector<std::unique_ptr<Kernel>> terms);

  Operation operation() const { return operation_; }
  int num_terms() const { return static_cast<int>(terms_.size()); }
  const Kernel& term(int i) const { return *terms_[i]; }
  // Offset of term i's parameters within GetParameters().
  int parameter_offset(int i) const { return offsets_[i]; }

  int num_parameters() const override { return offsets_.back(); }
  Eigen::VectorXd GetParameters() const override;
  void SetParameters(const Eigen::VectorXd& parameters) override;
  std::vector<std::string> ParameterNames() const override;
  double Evaluate(const double* a, const double* b) const override;
  double EvaluateWithGradient(const double* a, const double* b, double* gradient) const override;
  // When every term has one: the sum of the terms' gradients, or the product rule.
  bool HasInputGradient() const override;
  void InputGradient(const double* a, const double* b, double* gradient) const override;
  // Sums add their terms' sums; products use the default loop.
  void AddWeightedInputGradients(const double* x, const Eigen::Ref<const Eigen::MatrixXd>& points,
                                 const double* w1, const double* w2, double* sum1,
                                 double* sum2) const override;
  // Sums add their terms' blocks; products use the default loop.
  void AddBlock(const Eigen::Ref<const Eigen::MatrixXd>& a,
                const Eigen::Ref<const Eigen::MatrixXd>& b,
                Eigen::Ref<Eigen::MatrixXd> out) const override;
  // Sums whose every term has it; products do not.
  bool HasWeightedParameterGradients() const override;
  void AddWeightedParameterGradients(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                     const Eigen::Ref<const Eigen::MatrixXd>& b,
                                     const Eigen::Ref<const Eigen::MatrixXd>& w,
                                     double* gradient) const override;
  double CharacteristicLength() const override;
  // Sums: the largest of the terms'; products of decaying terms: the smallest.
  double NegligibleDistance() const override;
  std::unique_ptr<Kernel> Clone() const override;
  std::string Describe() const override;

 private:
  Operation operation_;
  std::vector<std::unique_ptr<Kernel>> terms_;
  std::vector<int> offsets_;  // num_terms + 1 entries
};

// Convenience constructors with isotropic length scales.
std::unique_ptr<Kernel> MakeMatern1(int dimension, double ell, double sf2);
std::unique_ptr<Kernel> MakeMatern3(int dimension, double ell, double sf2);
std::unique_ptr<Kernel> MakeMatern5(int dimension, double ell, double sf2);
std::unique_ptr<Kernel> MakeSquaredExponential(int dimension, double ell, double sf2);
std::unique_ptr<Kernel> MakeRationalQuadratic(int dimension, double ell, double sf2, double alpha);
std::unique_ptr<Kernel> MakeSparse(int dimension, double ell, double sf2);
std::unique_ptr<Kernel> MakeSum(std::unique_ptr<Kernel> a, std::unique_ptr<Kernel> b);
std::unique_ptr<Kernel> MakeProduct(std::unique_ptr<Kernel> a, std::unique_ptr<Kernel> b);
// The mapping kernel of thesis table 5.1: matern3(1.1524, 2.3134) + matern3(1.7172, 1.4413).
std::unique_ptr<Kernel> MakeThesisMappingKernel(int dimension);

}  // namespace gpmap

#endif  // GPMAP_GP_KERNEL_H_
