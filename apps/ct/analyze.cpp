// ct analyze VOLUME --out DIR: the per-particle measurement — segmentation (with the tube), candidates, pose by
// template matching, arm fits and bend angles — written as particles.csv and report.json.
#include <cmath>
#include <filesystem>
#include <optional>

#include <fmt/core.h>

#include "commands.hpp"
#include "ct/io/reader.hpp"
#include "ct/paraview.hpp"
#include "ct/pipeline.hpp"
#include "ct/tables.hpp"
#include "options.hpp"

namespace ct::app {

void add_analyze(CLI::App& app) {
  auto* cmd = app.add_subcommand("analyze", "measure every particle of a CT volume: centre, orientation, bend angles");
  struct Args {
    std::string volume, out, arm_points = "cylinder";
    VolumeArgs vol;
    SegmentArgs seg;
    bool no_bends = false, no_split = false, no_contacts = false, no_analyses = false;
    std::optional<double> shear_plane_z_vox;
    double psf_sigma_vox = 1.0, multi_ratio = 1.5, contact_box_d = 0.6, contact_fraction = kContactFraction,
           contact_max_gap_vox = ContactOptions{}.max_model_gap_vox;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("volume", a->volume, "volume file: .raw (+ .json sidecar), .tif/.tiff, TIFF folder, .h5, Nikon .vol")
      ->required();
  cmd->add_option("--out", a->out,
                  "output folder (created): particles.csv, contacts.csv, clusters.csv, profile.csv, report.json, "
                  "particles.vtk, contacts.vtk")
      ->required();
  add_volume_options(*cmd, a->vol);
  add_segment_options(*cmd, a->seg);
  cmd->add_option("--psf-sigma-vox", a->psf_sigma_vox, "scanner blur σ (voxels) in the template's edge model")
      ->capture_default_str()->group("Measurement");
  cmd->add_option("--multi-ratio", a->multi_ratio, "a core this many times one particle's holds several particles")
      ->capture_default_str()->group("Measurement");
  cmd->add_flag("--no-split", a->no_split, "do not split components that hold several particles")->group("Measurement");
  cmd->add_flag("--no-bends", a->no_bends, "pose only: no arm fits, no bend angles")->group("Measurement");
  cmd->add_option("--arm-points", a->arm_points, "how the arm lines are measured: cylinder (each arm's blurred cylinder fitted to the grey image; default), or lines through grey, core or skeleton points")
      ->check(CLI::IsMember({"cylinder", "grey", "core", "skeleton"}))->capture_default_str()->group("Measurement");
  cmd->add_flag("--no-contacts", a->no_contacts, "no contact detection (no contacts.csv)")->group("Contacts");
  cmd->add_option("--contact-box-d", a->contact_box_d, "side of the local test's box, in units of d (paper: 0.6)")
      ->capture_default_str()->group("Contacts");
  cmd->add_option("--contact-fraction", a->contact_fraction,
                  "the primary verdict's threshold: background + this fraction of the contrast")
      ->capture_default_str()->group("Contacts");
  cmd->add_option("--contact-max-gap-vox", a->contact_max_gap_vox,
                  "a contact also needs the fitted poses' gap to be at most this (voxels; inf: the box test alone)")
      ->capture_default_str()->group("Contacts");
  cmd->add_flag("--no-analyses", a->no_analyses, "no rigid cluster, Z, profile or fabric (no clusters.csv, profile.csv)")
      ->group("Analyses");
  cmd->add_option("--shear-plane-z-vox", a->shear_plane_z_vox,
                  "height z0 of the shear plane for the theta profile (default: mid-height of the particle centres)")
      ->group("Analyses");
  cmd->callback([a] {
    AnalyzeParams p;
    p.segment = a->seg.params();
    p.match.psf_sigma_vox = a->psf_sigma_vox;
    p.multi_volume_ratio = a->multi_ratio;
    p.split = !a->no_split;
    p.bends = !a->no_bends;
    p.arm_points = parse_arm_points(a->arm_points);
    p.skeleton.preserve_thin = true;
    p.contacts = !a->no_contacts;
    p.contact.local.box_d = a->contact_box_d;
    p.contact_fraction = a->contact_fraction;
    p.contact.max_model_gap_vox = a->contact_max_gap_vox;
    p.analyses = !a->no_analyses;
    p.analysis.shear_plane_z_vox = a->shear_plane_z_vox;
    p.validate();
    auto reader = io::open_volume(a->volume, a->vol.open_options());
    const std::filesystem::path out = a->out;
    make_output_dir(out);
    RunReport report;
    const Analysis an = analyze(*reader, p, report);
    write_text_file(out / "particles.csv", particles_csv(an));
    nlohmann::json j = segmentation_json(an.segmentation, p.segment);
    j["parameters"]["arm_points"] = std::string(arm_points_name(p.arm_points));
    j["parameters"]["bends"] = p.bends;
    j["parameters"]["split"] = p.split;
    j["parameters"]["psf_sigma_vox"] = p.match.psf_sigma_vox;
    const StarShape shape = p.segment.L_mm <= p.segment.d_mm ? StarShape::sphere(p.segment.d_mm)
                                                             : StarShape::hexapod(p.segment.d_mm, p.segment.L_mm);
    if (!shape.is_sphere() && p.bends) {
      const FitRange fr = arm_fit_range(shape, p.arms);
      j["arm_fit_range_mm"] = {fr.from_mm, fr.to_mm};
      j["arm_fit_range_vox"] = {fr.from_mm / an.segmentation.input.spacing.x_mm,
                                fr.to_mm / an.segmentation.input.spacing.x_mm};
    }
    j["particles"] = an.particles.size();
    write_text_file(out / "particles.vtk", particles_vtk(an, shape, an.segmentation.input.spacing.x_mm));
    if (an.contacts) {
      const ContactResult& c = *an.contacts;
      write_contacts_csv(out / "contacts.csv", c.contacts, c.thresholds, c.primary);
      write_text_file(out / "contacts.vtk", contacts_vtk(an));
      nlohmann::json t = nlohmann::json::array();
      for (std::size_t i = 0; i < c.thresholds.size(); ++i)
        t.push_back({{"name", c.threshold_names[i]},
                     {"threshold", c.thresholds[i]},
                     {"contacts", c.sweep[i].contacts},
                     {"wall_contacts", c.sweep[i].wall_contacts},
                     {"mean_z", c.sweep[i].mean_z},
                     {"mean_z_with_walls", c.sweep[i].mean_z_with_walls}});
      j["contacts"] = {{"candidates", c.contacts.size()},
                       {"bodies", c.bodies},
                       {"primary", c.threshold_names[c.primary]},
                       {"box_d", p.contact.local.box_d},
                       {"contrast_fraction", p.contact_fraction},
                       {"max_model_gap_vox", std::isfinite(p.contact.max_model_gap_vox)
                                                 ? nlohmann::json(p.contact.max_model_gap_vox)
                                                 : nlohmann::json("inf")},
                       {"max_rule", c.range.rule},
                       {"thresholds", t}};
    }
    if (an.analyses) {
      write_text_file(out / "clusters.csv", clusters_csv(scan_particles(an), *an.analyses));
      write_text_file(out / "profile.csv", profile_csv(*an.analyses));
      j["analyses"] = scan_analyses_json(*an.analyses);
    }
    j["report"] = report.to_json();
    write_text_file(out / "report.json", j.dump(2) + "\n");
    fmt::print("{}", report.table());
    fmt::print("{} particles → {}\n", an.particles.size(), (out / "particles.csv").string());
  });
}

}  // namespace ct::app
