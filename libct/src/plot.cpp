// Line plots with OpenCV; conventions in ct/plot.hpp.
#include "ct/plot.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/core.h>
#include <opencv2/imgproc.hpp>

#include "ct/error.hpp"

namespace ct {

namespace {

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
const cv::Scalar kBlack(0, 0, 0), kGrid(225, 225, 225), kWhite(255, 255, 255);

bool finite(double v) { return std::isfinite(v); }

std::string tick_label(double v, double step) {
  if (std::abs(v) < 1e-12 * step) v = 0;
  const int decimals = std::max(0, -static_cast<int>(std::floor(std::log10(step) + 1e-9)));
  return fmt::format("{:.{}f}", v, std::min(decimals, 6));
}

// The padded data range of one axis.
void data_range(const std::vector<double>& v, double& lo, double& hi) {
  lo = std::numeric_limits<double>::infinity();
  hi = -lo;
  for (double x : v)
    if (finite(x)) lo = std::min(lo, x), hi = std::max(hi, x);
  if (!(lo <= hi)) {
    lo = 0, hi = 1;
    return;
  }
  if (hi - lo <= 1e-12 * std::max(1.0, std::abs(hi))) {
    const double pad = lo == 0 ? 0.5 : 0.05 * std::abs(lo);
    lo -= pad, hi += pad;
    return;
  }
  const double pad = 0.05 * (hi - lo);
  lo -= pad, hi += pad;
}

void text(cv::Mat& img, const std::string& s, cv::Point at, double scale, const cv::Scalar& c, int align = 0) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, kFont, scale, 1, &base);
  if (align == 1) at.x -= sz.width / 2;   // centred
  if (align == 2) at.x -= sz.width;       // right
  cv::putText(img, s, at, kFont, scale, c, 1, cv::LINE_AA);
}

void draw_panel(cv::Mat& img, cv::Rect box, const PlotPanel& p, PanelFrame& f) {
  std::vector<double> xs, ys;
  for (const PlotSeries& s : p.series) {
    if (s.x.size() != s.y.size())
      throw ParameterError(fmt::format("plot series '{}': {} x values for {} y values", s.label, s.x.size(), s.y.size()));
    for (std::size_t k = 0; k < s.x.size(); ++k)
      if (finite(s.x[k]) && finite(s.y[k])) xs.push_back(s.x[k]), ys.push_back(s.y[k]);
  }
  data_range(xs, f.x0, f.x1);
  data_range(ys, f.y0, f.y1);
  f.area = cv::Rect(box.x + 70, box.y + 46, box.width - 90, box.height - 96);
  // grid and ticks
  for (double t : nice_ticks(f.x0, f.x1)) {
    if (t < f.x0 || t > f.x1) continue;
    const int px = static_cast<int>(std::lround(f.to_pixel(t, f.y0).x));
    cv::line(img, {px, f.area.y}, {px, f.area.br().y}, kGrid, 1);
    text(img, tick_label(t, (f.x1 - f.x0) / 5), {px, f.area.br().y + 16}, 0.4, kBlack, 1);
  }
  for (double t : nice_ticks(f.y0, f.y1)) {
    if (t < f.y0 || t > f.y1) continue;
    const int py = static_cast<int>(std::lround(f.to_pixel(f.x0, t).y));
    cv::line(img, {f.area.x, py}, {f.area.br().x, py}, kGrid, 1);
    text(img, tick_label(t, (f.y1 - f.y0) / 5), {f.area.x - 5, py + 4}, 0.4, kBlack, 2);
  }
  cv::rectangle(img, f.area, kBlack, 1);
  text(img, p.title, {box.x + box.width / 2, box.y + 18}, 0.5, kBlack, 1);
  text(img, p.x_label, {f.area.x + f.area.width / 2, f.area.br().y + 36}, 0.45, kBlack, 1);
  if (!p.y_label.empty()) {  // vertical, along the left edge: drawn on a strip and rotated
    int base = 0;
    const cv::Size sz = cv::getTextSize(p.y_label, kFont, 0.45, 1, &base);
    cv::Mat strip(sz.height + base + 4, sz.width + 4, CV_8UC3, cv::Scalar(255, 255, 255)), up;
    cv::putText(strip, p.y_label, {2, sz.height + 2}, kFont, 0.45, kBlack, 1, cv::LINE_AA);
    cv::rotate(strip, up, cv::ROTATE_90_COUNTERCLOCKWISE);
    const int y = std::max(box.y, f.area.y + f.area.height / 2 - up.rows / 2);
    const cv::Rect dst(box.x + 4, y, up.cols, std::min(up.rows, box.br().y - y));
    up(cv::Rect(0, 0, dst.width, dst.height)).copyTo(img(dst));
  }
  // series, clipped to the area
  cv::Mat roi = img(f.area);
  const cv::Point off(f.area.x, f.area.y);
  // The legend: a row between the title and the plot area; entries that do not fit go on further rows inside the
  // top of the plot area, each on a white patch (a profiles plot of many steps has many entries).
  int legend_x = f.area.x + 8, legend_y = f.area.y - 8;
  std::vector<std::pair<std::string, cv::Scalar>> legend;
  for (std::size_t n = 0; n < p.series.size(); ++n) {
    const PlotSeries& s = p.series[n];
    const cv::Scalar c = kPlotPalette[n % std::size(kPlotPalette)];
    bool have_prev = false;
    cv::Point prev;
    for (std::size_t k = 0; k < s.x.size(); ++k) {
      if (!(finite(s.x[k]) && finite(s.y[k]))) {
        have_prev = false;
        continue;
      }
      const cv::Point2d q = f.to_pixel(s.x[k], s.y[k]);
      const cv::Point pt(static_cast<int>(std::lround(q.x)) - off.x, static_cast<int>(std::lround(q.y)) - off.y);
      if (have_prev) cv::line(roi, prev, pt, c, 2, cv::LINE_AA);
      if (s.markers) cv::circle(roi, pt, 3, c, cv::FILLED, cv::LINE_AA);
      prev = pt;
      have_prev = true;
    }
    if (!s.label.empty()) legend.push_back({s.label, c});
  }
  for (const auto& [label, c] : legend) {
    int base = 0;
    const int w = 26 + cv::getTextSize(label, kFont, 0.4, 1, &base).width;
    if (legend_x + w > f.area.br().x - 4 && legend_x > f.area.x + 8) {  // next row
      legend_x = f.area.x + 8;
      legend_y = legend_y < f.area.y ? f.area.y + 16 : legend_y + 16;
    }
    if (legend_y > f.area.y) cv::rectangle(img, cv::Rect(legend_x - 3, legend_y - 12, w + 6, 16), kWhite, cv::FILLED);
    cv::line(img, {legend_x, legend_y - 4}, {legend_x + 20, legend_y - 4}, c, 2);
    text(img, label, {legend_x + 26, legend_y}, 0.4, kBlack);
    legend_x += w + 14;
  }
}

}  // namespace

std::vector<double> nice_ticks(double lo, double hi, int target) {
  if (!(finite(lo) && finite(hi) && lo < hi) || target < 1)
    throw ParameterError(fmt::format("nice_ticks: need a finite range lo < hi and target >= 1, found [{}, {}], {}", lo,
                                     hi, target));
  const double raw = (hi - lo) / target, mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= raw * 0.999) {
      step = m * mag;
      break;
    }
  std::vector<double> t;
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * step; v += step) t.push_back(v);
  return t;
}

cv::Point2d PanelFrame::to_pixel(double x, double y) const {
  return {area.x + (x - x0) / (x1 - x0) * area.width, area.y + area.height - (y - y0) / (y1 - y0) * area.height};
}

cv::Mat plot_panels(std::span<const PlotPanel> panels, int columns, int panel_w, int panel_h,
                    std::vector<PanelFrame>* frames) {
  if (panels.empty() || columns < 1 || panel_w < 200 || panel_h < 150)
    throw ParameterError(fmt::format("plot_panels: need a panel, columns >= 1 and panels of at least 200 x 150 pixels "
                                     "(found {} panels, {} columns, {} x {})",
                                     panels.size(), columns, panel_w, panel_h));
  const int cols = std::min<int>(columns, static_cast<int>(panels.size()));
  const int rows = (static_cast<int>(panels.size()) + cols - 1) / cols;
  cv::Mat img(rows * panel_h, cols * panel_w, CV_8UC3, cv::Scalar(255, 255, 255));
  if (frames) frames->assign(panels.size(), {});
  for (std::size_t n = 0; n < panels.size(); ++n) {
    PanelFrame f{};
    const int r = static_cast<int>(n) / cols, c = static_cast<int>(n) % cols;
    draw_panel(img, cv::Rect(c * panel_w, r * panel_h, panel_w, panel_h), panels[n], f);
    if (frames) (*frames)[n] = f;
  }
  return img;
}

cv::Mat series_plot(std::span<const SeriesScan> scans, const Series& s) {
  if (scans.size() != s.steps.size()) throw ParameterError("series_plot: one scan per step needed");
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> strain, theta, z, zc, zo, i2, i3, changed;
  std::string cut = "C";
  for (std::size_t k = 0; k < scans.size(); ++k) {
    const SeriesStep& st = s.steps[k];
    strain.push_back(scans[k].strain);
    theta.push_back(st.theta_total_deg);
    changed.push_back(st.cluster_changed);
    const ClusterAtCut* c = st.analyses.clusters.empty() ? nullptr : &st.analyses.clusters.front();
    if (c) cut = fmt::format("C (top {:g} %)", c->q_percent);
    z.push_back(c ? c->stats.mean_z : nan);
    zc.push_back(c ? c->stats.mean_z_cluster : nan);
    zo.push_back(c ? c->stats.mean_z_other : nan);
    i2.push_back(c && c->shape ? c->shape->i2_over_i1 : nan);
    i3.push_back(c && c->shape ? c->shape->i3_over_i1 : nan);
  }
  const std::vector<PlotPanel> panels = {
      {"total bending against the first scan", "strain", "theta_total (deg)", {{"theta_total", strain, theta}}},
      {"contact numbers", "strain", "<Z>", {{"<Z>", strain, z}, {"<Z>_C", strain, zc}, {"<Z>_O", strain, zo}}},
      {"shape of " + cut, "strain", "I_k / I_1", {{"I2/I1", strain, i2}, {"I3/I1", strain, i3}}},
      {"turnover of " + cut, "strain", "fraction new in C", {{"changed", strain, changed}}},
  };
  return plot_panels(panels, 2);
}

cv::Mat profiles_plot(std::span<const SeriesScan> scans, const Series& s) {
  if (scans.size() != s.steps.size()) throw ParameterError("profiles_plot: one scan per step needed");
  PlotPanel p{"<theta_i> in windows about the shear plane", "<theta_i> (deg)", "z - z0 (voxels)", {}};
  for (std::size_t k = 0; k < scans.size(); ++k) {
    PlotSeries ps{fmt::format("strain {:g}", scans[k].strain), {}, {}};
    for (const ProfileBin& b : s.steps[k].analyses.profile) {
      ps.x.push_back(b.mean);
      ps.y.push_back(b.z_centre);
    }
    p.series.push_back(std::move(ps));
  }
  return plot_panels(std::span<const PlotPanel>(&p, 1), 1, 560, 520);
}

}  // namespace ct
