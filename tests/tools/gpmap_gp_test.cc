// gpmap-gp end to end: runs the real binary on CSV files and compares its output with the
// library's own results; checks exit codes and messages for bad input.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/kernel_spec.h"
#include "gpmap/gp/multiclass.h"
#include "gpmap/gp/probabilistic_least_squares.h"
#include "gpmap/io/observation_csv.h"
#include "temporary_directory.h"
#include "tools/run_tool.h"

namespace gpmap {
namespace {

using Result = testing::ToolRun;

Result RunTool(const std::string& arguments) {
  return testing::RunTool(GPMAP_GP_BINARY, arguments);
}

class GpmapGpTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::mt19937 random(3);
    std::uniform_real_distribution<double> coordinate(-3, 3);
    std::ofstream train(Path("train.csv")), labels(Path("labels.csv")), test(Path("test.csv"));
    train << "# a comment line\n";
    for (int i = 0; i < 30; ++i) {
      const double x = coordinate(random), y = coordinate(random);
      train << "point," << x << "," << y << "," << std::sin(x) * std::cos(y) << "\n";
      labels << "point," << x << "," << y << "," << (x * x + y * y < 4 ? 1 : -1) << "\n";
    }
    train << "segment,-1,-1,1,1,0.2\n\n";
    labels << "segment,-3,0,-2.5,0,-1\n";
    for (int i = 0; i < 12; ++i)
      test << "point," << coordinate(random) << "," << coordinate(random) << "\n";
    test << "segment,0,0,1,0\n";
  }
  std::string Path(const std::string& name) const { return directory_.File(name); }
  std::vector<std::vector<double>> ReadRows(const std::string& name) const {
    std::ifstream in(Path(name));
    std::vector<std::vector<double>> rows;
    std::string line;
    while (std::getline(in, line)) {
      std::vector<double> row;
      std::stringstream fields(line);
      std::string field;
      while (std::getline(fields, field, ',')) row.push_back(std::stod(field));
      rows.push_back(row);
    }
    return rows;
  }
  testing::TemporaryDirectory directory_{"gpmap_gp_test"};
};

TEST_F(GpmapGpTest, RegressMatchesTheLibrary) {
  const std::string kernel = "matern3(ell=1.2,sf2=0.8)+se(ell=[0.5,2],sf2=0.1)";
  const Result result =
      RunTool("regress --kernel '" + kernel + "' --noise 0.02 --train " + Path("train.csv") +
              " --test " + Path("test.csv") + " --out " + Path("out.csv"));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  auto train = ReadObservationsCsvFile(Path("train.csv"), true);
  auto test = ReadObservationsCsvFile(Path("test.csv"), false, 2);
  ASSERT_TRUE(train.ok() && test.ok());
  GaussianProcessOptions options;
  options.noise_variance = 0.02;
  GaussianProcess gp(*ParseKernelSpec(kernel, 2), options);
  ASSERT_TRUE(gp.Fit(*train).ok());
  const Prediction expected = gp.Predict(*test);
  const auto rows = ReadRows("out.csv");
  ASSERT_EQ(static_cast<int>(rows.size()), test->size());
  for (int i = 0; i < test->size(); ++i) {
    ASSERT_EQ(rows[i].size(), 2u);
    EXPECT_NEAR(rows[i][0], expected.mean[i], 1e-9);
    EXPECT_NEAR(rows[i][1], expected.variance[i], 1e-9);
  }
  // One JSON line with the log marginal likelihood.
  std::ostringstream lml;
  lml.precision(12);
  lml << "\"log_marginal_likelihood\":" << gp.LogMarginalLikelihood();
  EXPECT_NE(result.output.find(lml.str()), std::string::npos) << result.output;
  EXPECT_EQ(result.output.front(), '{');
}

TEST_F(GpmapGpTest, OptimizingRaisesTheMarginalLikelihood) {
  const std::string common = "--kernel 'se(ell=3,sf2=0.1)' --noise 0.5 --train " +
                             Path("train.csv") + " --test " + Path("test.csv") + " --out " +
                             Path("out.csv");
  const Result fixed = RunTool("regress " + common);
  const Result learned =
      RunTool("regress " + common + " --optimize lml --optimizer sa --max-evaluations 400");
  ASSERT_EQ(fixed.exit_code, 0) << fixed.output;
  ASSERT_EQ(learned.exit_code, 0) << learned.output;
  auto lml = [](const std::string& json) {
    const size_t at = json.find("\"log_marginal_likelihood\":");
    return std::stod(json.substr(at + 26));
  };
  EXPECT_GT(lml(learned.output), lml(fixed.output) + 1.0);
  EXPECT_NE(learned.output.find("\"optimizer\":{\"algorithm\":\"sa\""), std::string::npos);
}

TEST_F(GpmapGpTest, ClassifyWritesProbitProbabilities) {
  const Result result =
      RunTool("classify --kernel 'matern3(ell=1)' --noise 0.2 --alpha 3 --beta 0.5 --train " +
              Path("labels.csv") + " --test " + Path("test.csv") + " --out " + Path("p.csv"));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  auto train = ReadObservationsCsvFile(Path("labels.csv"), true);
  auto test = ReadObservationsCsvFile(Path("test.csv"), false, 2);
  GaussianProcessOptions options;
  options.noise_variance = 0.2;
  GaussianProcess gp(MakeMatern3(2, 1.0, 1.0), options);
  ASSERT_TRUE(gp.Fit(*train).ok());
  const Eigen::VectorXd p = ProbitProbability(gp.Predict(*test), {3.0, 0.5});
  const auto rows = ReadRows("p.csv");
  ASSERT_EQ(static_cast<int>(rows.size()), test->size());
  for (int i = 0; i < test->size(); ++i) {
    ASSERT_EQ(rows[i].size(), 3u);
    EXPECT_NEAR(rows[i][2], p[i], 1e-9);
  }
  const Result laplace = RunTool(
      "classify --method laplace --likelihood logistic --kernel 'se(ell=1,sf2=4)' --train " +
      Path("labels.csv") + " --test " + Path("test.csv") + " --out " + Path("l.csv"));
  ASSERT_EQ(laplace.exit_code, 0) << laplace.output;
  for (const auto& row : ReadRows("l.csv")) {
    EXPECT_GE(row[2], 0.0);
    EXPECT_LE(row[2], 1.0);
  }
}

// Three classes (a disc, a corner, the rest) in the tool's CSV with an integer class column:
// the rows are "label,p_0,p_1,p_2" and equal the library's prediction; held-out accuracy.
TEST_F(GpmapGpTest, MulticlassWritesLabelsAndClassProbabilities) {
  auto truth = [](double x, double y) {
    return std::hypot(x + 1, y + 1) < 1.2 ? 1 : (x > 1 && y > 1 ? 2 : 0);
  };
  std::mt19937 random(4);
  std::uniform_real_distribution<double> coordinate(-3, 3);
  std::vector<int> test_labels;
  {
    std::ofstream train(Path("classes.csv")), test(Path("class_test.csv"));
    for (int i = 0; i < 250; ++i) {
      const double x = coordinate(random), y = coordinate(random);
      train << "point," << x << "," << y << "," << truth(x, y) << "\n";
    }
    for (int i = 0; i < 300; ++i) {
      const double x = coordinate(random), y = coordinate(random);
      test << "point," << x << "," << y << "\n";
      test_labels.push_back(truth(x, y));
    }
  }
  const Result result = RunTool("multiclass --kernel 'se(ell=0.7,sf2=1)' --optimize lml --train " +
                                Path("classes.csv") + " --test " + Path("class_test.csv") +
                                " --out " + Path("classes_out.csv"));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("\"classes\":3"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("\"class2.ell\""), std::string::npos) << result.output;
  const auto rows = ReadRows("classes_out.csv");
  ASSERT_EQ(rows.size(), test_labels.size());
  int right = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    ASSERT_EQ(rows[i].size(), 4u);
    EXPECT_NEAR(rows[i][1] + rows[i][2] + rows[i][3], 1.0, 1e-9);
    const int best = static_cast<int>(std::max_element(rows[i].begin() + 1, rows[i].end()) -
                                      rows[i].begin() - 1);
    EXPECT_EQ(static_cast<int>(rows[i][0]), best);
    right += best == test_labels[i] ? 1 : 0;
  }
  EXPECT_GT(right, 0.9 * rows.size());  // measured: 0.95
  // Without optimisation the rows equal the library's prediction at the given kernel.
  ASSERT_EQ(RunTool("multiclass --kernel 'se(ell=0.7,sf2=1)' --train " + Path("classes.csv") +
                    " --test " + Path("class_test.csv") + " --out " + Path("fixed.csv"))
                .exit_code,
            0);
  auto train = ReadObservationsCsvFile(Path("classes.csv"), true);
  Eigen::MatrixXd points(2, train->size());
  std::vector<int> labels;
  for (int i = 0; i < train->size(); ++i) {
    points.col(i) << train->start(i)[0], train->start(i)[1];
    labels.push_back(static_cast<int>(train->target(i)));
  }
  auto gp = MulticlassGaussianProcess::Create(*MakeSquaredExponential(2, 0.7, 1.0), 3);
  ASSERT_TRUE(gp->Fit(points, labels).ok());
  auto test = ReadObservationsCsvFile(Path("class_test.csv"), false, 2);
  Eigen::MatrixXd queries(2, test->size());
  for (int i = 0; i < test->size(); ++i) queries.col(i) << test->start(i)[0], test->start(i)[1];
  auto expected = gp->Predict(queries);
  const auto fixed = ReadRows("fixed.csv");
  for (int i = 0; i < test->size(); ++i) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(fixed[i][1 + c], expected->probability(c, i), 1e-9);
  }
  // Fractional classes, a single class, segments: exit code 2 with a message.
  {
    std::ofstream bad(Path("fraction.csv"));
    bad << "point,0,0,0\npoint,1,1,1.5\n";
    std::ofstream one(Path("one.csv"));
    one << "point,0,0,0\npoint,1,1,0\n";
  }
  const Result fraction = RunTool("multiclass --train " + Path("fraction.csv") + " --test " +
                                  Path("class_test.csv") + " --out " + Path("x.csv"));
  EXPECT_EQ(fraction.exit_code, 2);
  EXPECT_NE(fraction.output.find("integer classes"), std::string::npos) << fraction.output;
  const Result single = RunTool("multiclass --train " + Path("one.csv") + " --test " +
                                Path("class_test.csv") + " --out " + Path("x.csv"));
  EXPECT_EQ(single.exit_code, 2);
  EXPECT_NE(single.output.find("at least two classes"), std::string::npos) << single.output;
  const Result segments = RunTool("multiclass --train " + Path("classes.csv") + " --test " +
                                  Path("test.csv") + " --out " + Path("x.csv"));
  EXPECT_EQ(segments.exit_code, 2);
  EXPECT_NE(segments.output.find("point rows only"), std::string::npos) << segments.output;
}

TEST_F(GpmapGpTest, BadInputGetsAClearMessageAndExitCodeTwo) {
  {
    std::ofstream bad(Path("bad.csv"));
    bad << "point,1,2,0.5\npoint,1,x,0.5\n";
  }
  Result result = RunTool("regress --train " + Path("bad.csv") + " --test " + Path("test.csv") +
                          " --out " + Path("o.csv"));
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.output.find("bad.csv:2:"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("'x'"), std::string::npos) << result.output;

  result = RunTool("regress --kernel 'matern4(ell=1)' --train " + Path("train.csv") + " --test " +
                   Path("test.csv") + " --out " + Path("o.csv"));
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.output.find("unknown kernel 'matern4'"), std::string::npos) << result.output;

  result = RunTool("classify --train " + Path("train.csv") + " --test " + Path("test.csv") +
                   " --out " + Path("o.csv"));
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.output.find("-1 or +1"), std::string::npos) << result.output;

  result = RunTool("regress --train " + Path("missing.csv") + " --test " + Path("test.csv") +
                   " --out " + Path("o.csv"));
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.output.find("cannot open"), std::string::npos) << result.output;

  result = RunTool("regress --train " + Path("train.csv"));
  EXPECT_EQ(result.exit_code, 2);
  result = RunTool("regress --optimizer newton --optimize lml --train " + Path("train.csv") +
                   " --test " + Path("test.csv") + " --out " + Path("o.csv"));
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.output.find("unknown optimizer"), std::string::npos);
  EXPECT_EQ(RunTool("--help").exit_code, 0);
}

}  // namespace
}  // namespace gpmap
