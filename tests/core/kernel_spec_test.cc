// Kernel expressions: parsing, round trips through Describe(), and error messages.
#include "gpmap/gp/kernel_spec.h"

#include <gtest/gtest.h>

namespace gpmap {
namespace {

TEST(KernelSpecTest, ParsesTheThesisMappingKernel) {
  auto kernel = ParseKernelSpec("matern3(ell=1.1524,sf2=2.3134)+matern3(ell=1.7172,sf2=1.4413)", 2);
  ASSERT_TRUE(kernel.ok()) << kernel.status();
  auto reference = MakeThesisMappingKernel(2);
  const Eigen::Vector2d a(0.3, -0.2), b(1.4, 0.9);
  EXPECT_DOUBLE_EQ((*kernel)->Evaluate(a.data(), b.data()),
                   reference->Evaluate(a.data(), b.data()));
}

TEST(KernelSpecTest, EveryKernelRoundTripsThroughDescribe) {
  const char* specs[] = {"linear(ell=2,sf2=0.5)",      "matern1(ell=0.5)",
                         "matern3(ell=[0.5,2],sf2=3)", "matern5(L=[2,0.3,1])",
                         "nn(ell=1.5,sf2=2,sb2=0.4)",  "poly(ell=3,sf2=1,degree=3)",
                         "rq(ell=1,sf2=2,alpha=0.5)",  "se(ell=0.7)",
                         "sparse(ell=2.5,sf2=1.2)",    "se(ell=1)*(matern3(ell=2)+linear(ell=4))"};
  const Eigen::Vector2d a(0.3, -0.2), b(1.4, 0.9);
  for (const char* spec : specs) {
    auto kernel = ParseKernelSpec(spec, 2);
    ASSERT_TRUE(kernel.ok()) << spec << ": " << kernel.status();
    auto again = ParseKernelSpec((*kernel)->Describe(), 2);
    ASSERT_TRUE(again.ok()) << (*kernel)->Describe() << ": " << again.status();
    EXPECT_NEAR((*kernel)->Evaluate(a.data(), b.data()), (*again)->Evaluate(a.data(), b.data()),
                1e-12)
        << spec;
    EXPECT_EQ((*kernel)->num_parameters(), (*again)->num_parameters());
  }
}

TEST(KernelSpecTest, ProductBindsTighterThanSum) {
  auto kernel = ParseKernelSpec("se(ell=1,sf2=2)+se(ell=1,sf2=3)*se(ell=1,sf2=5)", 1);
  ASSERT_TRUE(kernel.ok());
  const double x = 0.0;
  EXPECT_DOUBLE_EQ((*kernel)->Evaluate(&x, &x), 2.0 + 15.0);
}

TEST(KernelSpecTest, ErrorsNameTheProblem) {
  struct Case {
    const char* spec;
    const char* message;
  };
  const Case cases[] = {{"matern4(ell=1)", "unknown kernel 'matern4'"},
                        {"se(ell=-1)", "ell must be positive"},
                        {"se(ell=[1,2,3])", "ARD needs one per dimension"},
                        {"se(alpha=2)", "'alpha' does not apply to se"},
                        {"se(ell=1", "expected ')'"},
                        {"se(ell=1)+", "expected a kernel name"},
                        {"poly(degree=1.5)", "positive integer"},
                        {"se(ell=1,ell=2)", "given twice"},
                        {"se(ell=abc)", "expected a number"}};
  for (const Case& c : cases) {
    auto kernel = ParseKernelSpec(c.spec, 2);
    ASSERT_FALSE(kernel.ok()) << c.spec;
    EXPECT_EQ(kernel.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(kernel.status().message().find(c.message), std::string::npos)
        << c.spec << " -> " << kernel.status().message();
  }
}

}  // namespace
}  // namespace gpmap
