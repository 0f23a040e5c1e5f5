// Hertz–Mindlin contact law with tangential history, Coulomb friction and restitution-derived damping (SI units).
//
// Model (the LAMMPS gran/hertz/history / LIGGGHTS "hertz + tangential_history" family, with the material form of
// the stiffnesses and a damping coefficient that reproduces the set restitution exactly — see below):
//   Effective properties of the pair (a, b); a wall is b with R_b = ∞, m_b = ∞:
//     1/E* = (1 − ν_a²)/E_a + (1 − ν_b²)/E_b
//     1/G* = 2 (2 − ν_a)(1 + ν_a)/E_a + 2 (2 − ν_b)(1 + ν_b)/E_b
//     1/R* = 1/r_a + 1/r_b   (r = capsule/sphere radius: each arm-pair contact is treated as the contact of two
//                              spheres of the arms' radii at the closest axis points — the sphere-equivalent choice,
//                              the same local law the paper's sphere clumps have)
//     1/m* = 1/m_a + 1/m_b   (translational masses, as in LAMMPS)
//   Normal (δ overlap, n from b to a, v = v_a − v_b at the contact point, v_n = v · n, δ̇ = −v_n):
//     S_n = 2 E* √(R* δ)                        normal tangent stiffness, dF_el/dδ
//     F_n = max(0, (4/3) E* √R* δ^{3/2} − 2 ζ √(m* S_n) v_n)      (never attractive)
//   Tangential (Mindlin no-slip stiffness, one history spring ξ per contact, carried while the contact lasts):
//     S_t = 8 G* √(R* δ)
//     ξ ← |ξ| (ξ − (ξ·n) n)/|ξ − (ξ·n) n|      (rotate the stored spring into the current tangent plane)
//     ξ ← ξ + v_t dt,   v_t = v − v_n n
//     F_t = −S_t ξ − 2 ζ √(m* S_t) v_t
//     if |F_t| > μ F_n:  F_t ← μ F_n F_t/|F_t|,  ξ ← −(F_t + 2 ζ √(m* S_t) v_t)/S_t   (slip: LAMMPS's rescaling)
//   Damping ratio ζ from the coefficient of restitution e. With this (Tsuji-type, ∝ δ^{1/4}) damping, the
//   collision in units δ = δ₀ x, t = t₀ τ, δ₀ = (m* v₀²/k)^{2/5}, t₀ = (m*/k)^{2/5} v₀^{−1/5}, k = (4/3)E*√R* is
//     x'' = −max(0, x^{3/2} + 2 √(3/2) ζ x^{1/4} x'),   x(0) = 0, x'(0) = 1,   e = −x'(τ_end)
//   — independent of v₀, E*, R*, m* (Antypov & Elliott 2011, EPL 94:50004, showed this for the unclamped form).
//   ζ(e) is obtained by solving this ODE (RK4, dτ = 2e-4) and inverting e(ζ) by bisection, so the set e is met
//   exactly, not to the few-% accuracy of the common closed form ζ ≈ −√(5/6) ln e / √(ln² e + π²) (LIGGGHTS),
//   which restitution_closed_form_zeta() returns for comparison. The same ζ damps the tangential spring.
//   Undamped collision: δ_max = (15 m* v₀² / (16 E* √R*))^{2/5}, duration t_c = τ_c t₀ with τ_c ≈ 3.218.
#pragma once
#include <Eigen/Dense>

namespace ct::dem {

struct Material {
  double E_pa = 1.5e9;        // Young's modulus
  double nu = 0.43;           // Poisson ratio
  double mu = 0.3;            // Coulomb friction coefficient (particle–particle)
  double rho_kg_m3 = 900.0;   // density
  static Material polypropylene() { return {1.5e9, 0.43, 0.3, 900.0}; }  // the paper's hexapods
  static Material acrylic() { return {3.0e9, 0.35, 0.36, 1180.0}; }      // the paper's spheres
};

double effective_modulus_pa(const Material& a, const Material& b);        // E*
double effective_shear_modulus_pa(const Material& a, const Material& b);  // G*

// The dimensionless collision of the header: restitution e(ζ) and the duration τ_end; ζ(e) by inversion.
struct DimensionlessCollision {
  double restitution = 1.0;
  double duration = 0.0;     // τ_end (contact duration in units of t₀)
  double max_overlap = 0.0;  // x_max (δ_max in units of δ₀)
};
DimensionlessCollision dimensionless_collision(double zeta);
double damping_ratio_from_restitution(double e);  // throws ParameterError unless 0 < e ≤ 1
double restitution_closed_form_zeta(double e);    // the LIGGGHTS closed form, for comparison only

// One pair law: effective constants of the header for a given pair of materials (E* may be softened).
struct ContactLaw {
  double E_eff_pa = 0.0;
  double G_eff_pa = 0.0;
  double mu = 0.0;
  double zeta = 0.0;       // damping ratio from e (0: undamped)
  bool linear = false;     // linear spring F_n = k_lin δ (the paper's treatment of the support); no friction
  double k_lin_n_m = 0.0;  // used when linear
};
// E* and G* scaled by modulus_softening; ParameterError unless modulus_softening ∈ (0, 1], mu ≥ 0 and 0 < e ≤ 1.
ContactLaw make_contact_law(const Material& a, const Material& b, double restitution, double mu,
                            double modulus_softening = 1.0);

struct ContactForce {
  Eigen::Vector3d force_on_a{0, 0, 0};  // F_n n + F_t (on a; b receives the opposite)
  double fn_n = 0.0;                    // F_n ≥ 0
  double ft_n = 0.0;                    // |F_t|
  bool sliding = false;
};

// Evaluates the law for one contact and advances its tangential spring xi_m by one step dt_s.
ContactForce hertz_mindlin_force(const ContactLaw& law, double R_eff_m, double m_eff_kg, double overlap_m,
                                 const Eigen::Vector3d& normal, const Eigen::Vector3d& v_rel_m_s, Eigen::Vector3d& xi_m,
                                 double dt_s);

// Elastic potential energy of the normal Hertz spring, (8/15) E* √R* δ^{5/2} (the undamped energy test).
double hertz_normal_energy_j(const ContactLaw& law, double R_eff_m, double overlap_m);

}  // namespace ct::dem
