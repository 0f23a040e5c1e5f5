// The stress analyses of a DEM scene as tables — see ct/stress_tables.hpp.
#include "ct/stress_tables.hpp"

#include <cmath>
#include <set>
#include <unordered_map>

#include <fmt/core.h>

#include "ct/error.hpp"
#include "ct/particle.hpp"
#include "ct/units.hpp"

namespace ct {
namespace {


// A number for the CSV: 12 significant digits; empty when not finite (σ3/σ1 of an empty region).
std::string csv12(double v) { return std::isfinite(v) ? fmt::format("{:.12g}", v) : std::string(); }
// Appends ",v" (GCC 12 warns falsely, -Wrestrict, on `"," + std::string`).
void cell(std::string& s, double v) {
  s += ',';
  s += csv12(v);
}

// "name_xx_pa,name_xy_pa,…" row by row.
std::string tensor_header() {
  std::string h;
  for (const char* a : {"x", "y", "z"})
    for (const char* b : {"x", "y", "z"}) h += fmt::format(",sigma_{}{}_pa", a, b);
  return h;
}
std::string tensor_cells(const Eigen::Matrix3d& m) {
  std::string s;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) cell(s, m(a, b));
  return s;
}
std::string principal_cells(const PrincipalStress& p) {
  std::string s;
  for (int k = 0; k < 3; ++k) cell(s, p.values_pa[k]);
  return s;
}
std::string invariant_cells(const PrincipalStress& p) {
  std::string s;
  for (double v : {p.p_pa, p.q_paper_pa, p.q_von_mises_pa, p.ratio31}) cell(s, v);
  return s;
}
constexpr const char* kPrincipalHeader = ",sigma1_pa,sigma2_pa,sigma3_pa";
constexpr const char* kInvariantHeader = ",p_pa,q_paper_pa,q_von_mises_pa,sigma3_over_sigma1";

double meta_number(const synth::Scene& s, const char* key, const std::string& name) {
  const auto& v = s.meta.at(key);
  if (!v.is_number()) throw InputError(fmt::format("{}: meta.{} is not a number", name, key));
  return v.get<double>();
}

double shape_span_mm(const synth::Scene& s, const std::string& name) {
  std::set<double> spans;
  for (const auto& p : s.particles) spans.insert(s.shapes[static_cast<std::size_t>(p.shape)].L_mm);
  if (spans.empty()) throw InputError(fmt::format("{}: no particles", name));
  if (spans.size() > 1)
    throw ParameterError(fmt::format("{}: particles of {} different spans L: give L", name, spans.size()));
  return *spans.begin();
}

}  // namespace

synth::Scene read_scene_with_forces(const std::filesystem::path& path) {
  const nlohmann::json j = synth::read_scene_json(path);
  const auto it = j.find("contacts");
  if (it == j.end() || !it->is_array() || it->empty())
    throw InputError(fmt::format("{}: no contact forces (the scene has no contacts; ct dem's scene.json and "
                                 "shear_<k>.json have them)",
                                 path.string()));
  for (std::size_t k = 0; k < it->size(); ++k)
    if (!(*it)[k].is_object() || !(*it)[k].contains("force_n"))
      throw InputError(fmt::format("{}: no contact forces (contacts[{}] has no force_n)", path.string(), k));
  return synth::scene_from_json(j, path.string());
}

SceneStress scene_stress(const synth::Scene& scene, const SceneStressParams& p, const std::string& name) {
  SceneStress out;
  out.name = name;
  out.walls = p.walls;
  if (p.shear_plane_mm) {
    out.shear_plane_mm = *p.shear_plane_mm;
  } else if (scene.meta.contains("shear_plane_mm")) {
    out.shear_plane_mm = meta_number(scene, "shear_plane_mm", name);
  } else {
    throw ParameterError(fmt::format("{}: no shear plane in the scene's meta (not a ct dem shear snapshot): give "
                                     "the shear plane height (--shear-plane-mm)",
                                     name));
  }
  if (!std::isfinite(out.shear_plane_mm))
    throw ParameterError(fmt::format("{}: shear plane {} mm is not finite", name, out.shear_plane_mm));
  out.L_mm = p.L_mm ? *p.L_mm : shape_span_mm(scene, name);
  if (!(out.L_mm > 0) || !std::isfinite(out.L_mm))
    throw ParameterError(fmt::format("{}: L = {} mm must be > 0", name, out.L_mm));
  if (scene.tubes.empty())
    throw ParameterError(fmt::format("{}: no tube in the scene (the regions' axis and radius are its first tube's)",
                                     name));
  const synth::Tube& t0 = scene.tubes.front();
  if (std::abs(std::abs(t0.axis_dir.z()) - 1.0) > 1e-9)
    throw ParameterError(fmt::format("{}: tubes[0] is not vertical", name));
  ShearGeometry& g = out.geometry;
  g.axis_x_m = kMm * t0.axis_point_mm.x();
  g.axis_y_m = kMm * t0.axis_point_mm.y();
  g.plane_z_m = kMm * out.shear_plane_mm;
  g.radius_m = kMm * t0.inner_radius_mm;
  g.length_m = kMm * out.L_mm;
  if (scene.meta.contains("shear_direction_xy")) {
    const auto& d = scene.meta.at("shear_direction_xy");
    if (!d.is_array() || d.size() != 2 || !d[0].is_number() || !d[1].is_number())
      throw InputError(fmt::format("{}: meta.shear_direction_xy is not [x, y]", name));
    g.shear_dir = Eigen::Vector2d(d[0].get<double>(), d[1].get<double>());
  }
  if (scene.tubes.size() >= 2)  // a shear cell: the top tube moved by the displacement
    g.top_axis_offset_m = kMm * (scene.tubes[1].axis_point_mm - t0.axis_point_mm).head<2>();
  if (scene.meta.contains("shear_displacement_mm"))
    out.displacement_mm = meta_number(scene, "shear_displacement_mm", name);
  g.validate();

  // particles, then the contacts as forces on them (SI); ids checked here so a message can name the scene
  std::vector<ParticleCentre> centres;
  std::unordered_map<std::int64_t, std::size_t> index;
  for (const auto& sp : scene.particles) {
    index.emplace(sp.id, centres.size());
    centres.push_back({sp.id, kMm * sp.centre_mm});
    ParticleStressRow row;
    row.id = sp.id;
    row.centre_mm = sp.centre_mm;
    row.volume_m3 = 1e-9 * volume_mm3(scene.shapes[static_cast<std::size_t>(sp.shape)]);
    out.particles.push_back(row);
  }
  std::vector<ContactForce> cs;
  auto add = [&](std::int64_t id, const synth::SceneContact& c, const Eigen::Vector3d& f, bool wall, std::size_t k) {
    const auto it = index.find(id);
    if (it == index.end())
      throw InputError(fmt::format("{}: contacts[{}] names particle {}, which the scene does not have", name, k, id));
    ++(wall ? out.particles[it->second].wall_contacts : out.particles[it->second].contacts);
    cs.push_back({id, kMm * c.point_mm, f, kMm * c.overlap_mm});
  };
  for (std::size_t k = 0; k < scene.contacts.size(); ++k) {
    const synth::SceneContact& c = scene.contacts[k];
    if (c.b < 0 && !p.walls) continue;
    add(c.a, c, -c.force_n, c.b < 0, k);  // force_n is on b by a
    if (c.b >= 0) add(c.b, c, c.force_n, false, k);
  }
  out.contact_ends = cs.size();

  const std::vector<Eigen::Matrix3d> sums = particle_stresses_pa(cs, centres, 1.0);  // Σ f ⊗ r
  const std::vector<double> theta = dem_bending(cs, centres);
  double solid_m3 = 0;
  for (std::size_t i = 0; i < out.particles.size(); ++i) {
    ParticleStressRow& r = out.particles[i];
    r.sigma_pa = sums[i] / r.volume_m3;
    r.principal = principal_stress(r.sigma_pa);
    r.theta = theta[i];
    solid_m3 += r.volume_m3;
  }

  std::vector<double> th;
  for (int b = 1; b <= kPhiBins; ++b) th.push_back(90.0 * b / kPhiBins);
  const ShearRegion kRegions[] = {ShearRegion::window4L, ShearRegion::top_front, ShearRegion::top_back,
                                  ShearRegion::bottom_front, ShearRegion::bottom_back};
  for (std::size_t k = 0; k < kStressRegionNames.size(); ++k) {
    RegionStressRow r;
    r.name = kStressRegionNames[k];
    const std::vector<ParticleCentre> in = k == 0 ? centres : particles_in_region(centres, g, kRegions[k - 1]);
    r.particles = in.size();
    r.volume_m3 = k == 0 ? solid_m3 : region_volume_m3(g, kRegions[k - 1]);
    r.sigma_pa = stress_tensor_pa(cs, in, r.volume_m3);
    r.principal = principal_stress(r.sigma_pa);
    const std::vector<double> phi = contact_phi_deg(cs, in);
    for (double v : phi) r.contact_ends += std::isnan(v) ? 0 : 1;
    r.phi_counts = phi_histogram(phi, kPhiBins);
    r.decomposition = phi_decomposition(cs, in, r.volume_m3, th);
    out.regions.push_back(std::move(r));
  }
  return out;
}

std::string stress_particles_csv(const SceneStress& s) {
  std::string t = "id,x_mm,y_mm,z_mm,volume_m3" + tensor_header() + kPrincipalHeader + kInvariantHeader +
                  ",theta,contacts,wall_contacts\n";
  for (const auto& r : s.particles)
    t += fmt::format("{},{},{},{},{}", r.id, csv12(r.centre_mm.x()), csv12(r.centre_mm.y()), csv12(r.centre_mm.z()),
                     csv12(r.volume_m3)) +
         tensor_cells(r.sigma_pa) + principal_cells(r.principal) + invariant_cells(r.principal) +
         fmt::format(",{},{},{}\n", csv12(r.theta), r.contacts, r.wall_contacts);
  return t;
}

std::string stress_regions_csv(const SceneStress& s) {
  std::string t = "region,particles,contact_ends,volume_m3" + tensor_header() + kPrincipalHeader;
  for (int k = 1; k <= 3; ++k) t += fmt::format(",axis{0}_x,axis{0}_y,axis{0}_z", k);
  t += std::string(kInvariantHeader) + ",antisymmetric_norm_pa\n";
  for (const auto& r : s.regions) {
    t += fmt::format("{},{},{},{}", r.name, r.particles, r.contact_ends, csv12(r.volume_m3)) + tensor_cells(r.sigma_pa) +
         principal_cells(r.principal);
    for (int k = 0; k < 3; ++k)
      for (int c = 0; c < 3; ++c) cell(t, r.principal.axes(c, k));
    t += invariant_cells(r.principal);
    cell(t, r.principal.antisymmetric_norm_pa);
    t += '\n';
  }
  return t;
}

std::string stress_phi_csv(const SceneStress& s) {
  std::string t = "region,phi_lo_deg,phi_hi_deg,count,phi_th_deg,sigma3_proj_over_sigma1,sigma3_eigen_over_sigma1\n";
  for (const auto& r : s.regions)
    for (int b = 0; b < kPhiBins; ++b) {
      const auto& d = r.decomposition[static_cast<std::size_t>(b)];
      t += fmt::format("{},{},{},{},{},{},{}\n", r.name, csv12(90.0 * b / kPhiBins), csv12(90.0 * (b + 1) / kPhiBins),
                       r.phi_counts[static_cast<std::size_t>(b)], csv12(d.phi_th_deg), csv12(d.sigma3_proj_over_sigma1),
                       csv12(d.sigma3_eigen_over_sigma1));
    }
  return t;
}

std::string stress_series_csv(const std::vector<SceneStress>& scenes) {
  std::string t = "scene,displacement_mm,window_particles,window_p_pa,window_q_paper_pa,window_q_von_mises_pa,"
                  "window_sigma1_pa,window_sigma3_pa,window_sigma3_over_sigma1,top_back_sigma3_over_sigma1\n";
  for (const auto& s : scenes) {
    const RegionStressRow& w = s.regions.at(1);
    const PrincipalStress& p = w.principal;
    t += fmt::format("{},{},{},{},{},{},{},{},{},{}\n", s.name, s.displacement_mm ? csv12(*s.displacement_mm) : "",
                     w.particles, csv12(p.p_pa), csv12(p.q_paper_pa), csv12(p.q_von_mises_pa), csv12(p.values_pa[0]),
                     csv12(p.values_pa[2]), csv12(p.ratio31), csv12(s.regions.at(3).principal.ratio31));
  }
  return t;
}

nlohmann::json stress_summary_json(const SceneStress& s) {
  const ShearGeometry& g = s.geometry;
  nlohmann::json j = {{"scene", s.name},
                      {"particles", s.particles.size()},
                      {"contact_ends", s.contact_ends},
                      {"walls_in_sigma", s.walls},
                      {"shear_plane_mm", s.shear_plane_mm},
                      {"L_mm", s.L_mm},
                      {"tube_axis_xy_mm", {g.axis_x_m / kMm, g.axis_y_m / kMm}},
                      {"tube_radius_mm", g.radius_m / kMm},
                      {"top_axis_offset_xy_mm", {g.top_axis_offset_m.x() / kMm, g.top_axis_offset_m.y() / kMm}},
                      {"shear_direction_xy", {g.shear_dir.x(), g.shear_dir.y()}},
                      {"displacement_mm", s.displacement_mm ? nlohmann::json(*s.displacement_mm) : nlohmann::json()}};
  nlohmann::json regions = nlohmann::json::object();
  auto finite = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); };
  for (const auto& r : s.regions) {
    const PrincipalStress& p = r.principal;
    regions[r.name] = {{"particles", r.particles},
                       {"volume_m3", r.volume_m3},
                       {"p_pa", p.p_pa},
                       {"q_paper_pa", p.q_paper_pa},
                       {"q_von_mises_pa", p.q_von_mises_pa},
                       {"sigma123_pa", {p.values_pa[0], p.values_pa[1], p.values_pa[2]}},
                       {"sigma3_over_sigma1", finite(p.ratio31)},
                       {"antisymmetric_norm_pa", p.antisymmetric_norm_pa}};
  }
  j["regions"] = regions;
  return j;
}

}  // namespace ct
