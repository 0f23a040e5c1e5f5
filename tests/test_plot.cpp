// Line plots (ct/plot): 1-2-5 ticks against hand-worked ranges; a drawn series lands on the pixels its data map to
// (the frame's mapping checked against the axes' corners), NaN breaks the line, the legend and palette colours are
// used in series order; the series figures of ct series have their panels and one curve per step.
#include "ct/plot.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "ct/error.hpp"

using namespace ct;

namespace {

bool has_colour_near(const cv::Mat& img, cv::Point2d p, const cv::Scalar& c, int r = 2) {
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const int x = static_cast<int>(std::lround(p.x)) + dx, y = static_cast<int>(std::lround(p.y)) + dy;
      if (x < 0 || y < 0 || x >= img.cols || y >= img.rows) continue;
      const cv::Vec3b v = img.at<cv::Vec3b>(y, x);
      if (std::abs(v[0] - c[0]) + std::abs(v[1] - c[1]) + std::abs(v[2] - c[2]) < 30) return true;
    }
  return false;
}

}  // namespace

TEST(Plot, NiceTicks) {
  EXPECT_EQ(nice_ticks(0, 1), (std::vector<double>{0, 0.2, 0.4, 0.6000000000000001, 0.8, 1}));
  const auto t = nice_ticks(-3.7, 12.2);  // raw step 3.18 → 5
  ASSERT_EQ(t.size(), 3u);
  EXPECT_DOUBLE_EQ(t[0], 0);
  EXPECT_DOUBLE_EQ(t[2], 10);
  const auto u = nice_ticks(0.0013, 0.0021, 4);  // raw step 2e-4 → 2e-4
  ASSERT_EQ(u.size(), 4u);
  EXPECT_NEAR(u[0], 0.0014, 1e-12);
  EXPECT_NEAR(u[3], 0.0020, 1e-12);
  EXPECT_THROW(nice_ticks(1, 1), ParameterError);
  EXPECT_THROW(nice_ticks(0, std::numeric_limits<double>::quiet_NaN()), ParameterError);
}

TEST(Plot, SeriesLandOnTheirPixels) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  PlotPanel p{"t", "x", "y",
              {{"a", {0, 1, 2, 3, 4}, {0, 10, 20, 30, 40}}, {"b", {0, 1, 2, 3, 4}, {40, nan, 20, 10, 0}}}};
  std::vector<PanelFrame> f;
  const cv::Mat img = plot_panels(std::span<const PlotPanel>(&p, 1), 1, 520, 360, &f);
  ASSERT_EQ(img.cols, 520);
  ASSERT_EQ(img.rows, 360);
  ASSERT_EQ(f.size(), 1u);
  // the range is the data's padded by 5 %
  EXPECT_NEAR(f[0].x0, -0.2, 1e-12);
  EXPECT_NEAR(f[0].x1, 4.2, 1e-12);
  EXPECT_NEAR(f[0].y0, -2, 1e-12);
  EXPECT_NEAR(f[0].y1, 42, 1e-12);
  const cv::Point2d bl = f[0].to_pixel(f[0].x0, f[0].y0), tr = f[0].to_pixel(f[0].x1, f[0].y1);
  EXPECT_NEAR(bl.x, f[0].area.x, 1e-9);
  EXPECT_NEAR(bl.y, f[0].area.y + f[0].area.height, 1e-9);
  EXPECT_NEAR(tr.x, f[0].area.x + f[0].area.width, 1e-9);
  EXPECT_NEAR(tr.y, f[0].area.y, 1e-9);
  // series a: its data points and the midpoints between them carry colour 0 (but at x = 2, where b is drawn over it)
  for (double x : {0.0, 0.5, 1.0, 1.5, 2.5, 3.0, 3.5, 4.0}) EXPECT_TRUE(has_colour_near(img, f[0].to_pixel(x, 10 * x), kPlotPalette[0])) << x;
  // series b: its points carry colour 1; the NaN at x = 1 breaks the line: nothing of colour 1 midway to x = 0.5
  for (double x : {0.0, 2.0, 3.0, 4.0}) EXPECT_TRUE(has_colour_near(img, f[0].to_pixel(x, 40 - 10 * x), kPlotPalette[1]));
  EXPECT_TRUE(has_colour_near(img, f[0].to_pixel(2.5, 15), kPlotPalette[1]));
  EXPECT_FALSE(has_colour_near(img, f[0].to_pixel(0.5, 35), kPlotPalette[1], 4));
  // a point far from both lines stays background white
  const cv::Vec3b bg = img.at<cv::Vec3b>(cv::Point(f[0].to_pixel(1.3, 34.0)));
  EXPECT_EQ(bg, cv::Vec3b(255, 255, 255));
  PlotPanel bad{"t", "x", "y", {{"a", {0, 1}, {0}}}};
  EXPECT_THROW(plot_panels(std::span<const PlotPanel>(&bad, 1)), ParameterError);
  EXPECT_THROW(plot_panels({}), ParameterError);
}

TEST(Plot, SeriesFigures) {
  // Three steps with hand-set analyses: the series figure has four panels (2 × 2), the profile one curve per step.
  std::vector<SeriesScan> scans(3);
  Series s;
  s.steps.resize(3);
  for (int k = 0; k < 3; ++k) {
    scans[k].strain = 0.1 * k;
    s.steps[k].theta_total_deg = 10.0 * k;
    ClusterAtCut c;
    c.q_percent = 14;
    c.stats.mean_z = 4 + k;
    s.steps[k].analyses.clusters = {c};
    for (int b = 0; b < 5; ++b) s.steps[k].analyses.profile.push_back({double(b - 2) * 10.0, 3, 1.0 + k + 0.1 * b});
  }
  const cv::Mat a = series_plot(scans, s);
  EXPECT_EQ(a.cols, 2 * 520);
  EXPECT_EQ(a.rows, 2 * 360);
  const cv::Mat b = profiles_plot(scans, s);
  EXPECT_EQ(b.cols, 560);
  EXPECT_EQ(b.rows, 520);
  // each step's curve is drawn in its palette colour
  for (int k = 0; k < 3; ++k) {
    int n = 0;
    for (int y = 0; y < b.rows; ++y)
      for (int x = 0; x < b.cols; ++x) {
        const cv::Vec3b v = b.at<cv::Vec3b>(y, x);
        n += v == cv::Vec3b(kPlotPalette[k][0], kPlotPalette[k][1], kPlotPalette[k][2]);
      }
    EXPECT_GT(n, 100) << k;
  }
  scans.pop_back();
  EXPECT_THROW(series_plot(scans, s), ParameterError);
}

// Many labelled series (a profiles plot of a long series): the legend wraps onto rows inside the panel instead of
// running past its right edge, and every entry's colour is drawn.
TEST(Plot, LongLegendsWrapInsideThePanel) {
  PlotPanel p{"many", "x", "y", {}};
  // an unlabelled series at y = 1 (palette colour 0) sets the top of the range; seven labelled ones (colours 1–7),
  // labels as profiles_plot's, lie at y = −1, the bottom: three rows' worth of legend, and no data in the upper half
  // but the unlabelled line at the very top
  p.series.push_back({"", {0, 1}, {1.0, 1.0}, false});
  for (int n = 1; n < 8; ++n) p.series.push_back({"strain 0.0" + std::to_string(n), {0, 1}, {-1.0, -1.0}, false});
  std::vector<PanelFrame> frames;
  const cv::Mat img = plot_panels(std::span<const PlotPanel>(&p, 1), 2, 400, 300, &frames);
  ASSERT_EQ(frames.size(), 1u);
  const cv::Rect area = frames[0].area;
  // nothing drawn right of the plot area (the axis frame's column and beyond) in the rows above it
  for (int y = 0; y < area.y; ++y)
    for (int x = area.br().x + 2; x < img.cols; ++x)
      ASSERT_EQ(img.at<cv::Vec3b>(y, x), cv::Vec3b(255, 255, 255)) << x << "," << y;
  // each labelled series' colour appears in the upper half of the panel: in its legend entry
  for (int n = 1; n < 8; ++n) {
    const cv::Scalar c = kPlotPalette[n];
    const cv::Vec3b want(static_cast<uchar>(c[0]), static_cast<uchar>(c[1]), static_cast<uchar>(c[2]));
    int found = 0;
    for (int y = 0; y < area.y + area.height / 2; ++y)
      for (int x = 0; x < img.cols; ++x) found += img.at<cv::Vec3b>(y, x) == want;
    EXPECT_GE(found, 10) << "legend entry " << n;
  }
}
