//! The `layered` skin preset: a surface, a scattering epidermis, a thin blood-bearing papillary
//! dermis and a reticular dermis whose blood (where the arterioles are) is the `fblood` map and
//! the blood a pulse moves; layers combined in closed form.
//!
//! Per band, with Kubelka–Munk coefficients k = μa, s = μs' (the convention of the paper's
//! dermis, eq. 7, which this reduces to for one layer on a black backing):
//!   epidermis  μa = fmel·μ_mel + (1 − fmel)·μ_base,  μs' = A_EPI·(λ/500)^−B_EPI,  d = D_EPI
//!   papillary  μa = F_PAP·μ_blood + (1 − F_PAP)·μ_base, μs' = the paper's, d = D_PAP
//!   reticular  μa = fblood·μ_blood,art + (1 − fblood)·μ_base, μs' = the paper's, d = D_RET
//!   each slab (stable form, see `km_slab`): R = s·G/N, T = 2E/N, E = e^{−qd},
//!     q = √(k(k+2s)), G = 2d·φ(2qd), N = (s+k)·G + 1 + E²
//!   layers top 1 over 2 (diffuse light, symmetric slabs): R = R1 + T1²R2/(1 − R1R2)
//!   surface (Saunderson 1942): R_meas = r_e + (1 − r_e)(1 − r_i)·R_body/(1 − r_i·R_body),
//!     r_e = ((n−1)/(n+1))² (Fresnel at normal incidence: what an 8° spectrophotometer with the
//!     specular component included sees), r_i = Fresnel reflectance inside averaged over a
//!     Lambertian hemisphere (the light the body sends back up).
//!
//! Sourced constants: μ_mel, μ_base, μ_blood, the dermal μs' and c_Hb as PHYSICS.md §2;
//! n = 1.5 (skin 1.40–1.55: dermis ≈ 1.40, stratum corneum ≈ 1.55; Tuchin, Tissue Optics;
//! r_e = 4 %, the "≈ 4 % neutral surface reflection" a spectrophotometer sees);
//! arterial saturation 0.97 (the blood a pulse adds is arterial); the epidermal μs' slope
//! B_EPI ≈ 0.7 (in-vitro epidermis falls from 32 to 21 cm⁻¹ over 400–800 nm, b ≈ 0.6).
//! Thicknesses lie in the measured ranges (living epidermis 50–150 µm, papillary dermis
//! 100–200 µm, facial dermis 1–2 mm). Fitted constants (to measured skin colour and the blood
//! volume pulse signature; `bench --only fidelity` measures the result): A_EPI, D_EPI, F_PAP.
//! KM over-counts back-scatter in a layer thinner than one transport mean free path, which is
//! why the fitted A_EPI is an order below in-vitro μs'. The fit wanted less papillary blood
//! than the 2–4 % often quoted: F_PAP = 0.01 is the compromise (at 0.02 light skin's b* left
//! its measured range in the fit). `scripts/layered_reference.py` is the NumPy twin.

/// Refractive index of the skin surface.
pub const N_SKIN: f64 = 1.5;
/// Living epidermis thickness, cm (fitted within 50–150 µm).
pub const D_EPI_CM: f64 = 0.013;
/// Papillary dermis thickness, cm.
pub const D_PAP_CM: f64 = 0.01;
/// Reticular dermis thickness, cm (black backing below).
pub const D_RET_CM: f64 = 0.2;
/// Blood volume fraction of the papillary capillaries (fitted; measured 1–5 %).
pub const F_PAP: f64 = 0.01;
/// Effective epidermal reduced scattering at 500 nm, cm⁻¹ (fitted) and its slope.
/// (The fit: a NumPy twin of this module, Nelder–Mead on the per-type CIELAB targets and the
/// signature; then the type ranges tuned with `bench --only fidelity`.)
pub const A_EPI_CM: f64 = 10.5;
pub const B_EPI: f64 = 0.69;
/// Oxygen saturation of the reticular (arteriolar) blood.
pub const SATURATION_ART: f64 = 0.97;

/// Per-band coefficients of the layered model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LayeredBand {
    /// Epidermal μa = epi0 + epi_mel·fmel (cm⁻¹) and μs' (cm⁻¹).
    pub epi0: f64,
    pub epi_mel: f64,
    pub epi_s: f64,
    /// Papillary μa (cm⁻¹; no fblood term).
    pub pap_a: f64,
    /// Reticular μa = ret0 + ret_blood·fblood (cm⁻¹).
    pub ret0: f64,
    pub ret_blood: f64,
    /// Dermal μs' (cm⁻¹).
    pub mu_s: f64,
}

/// The surface: external (r_e) and internal diffuse (r_i) reflectances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    pub r_e: f64,
    pub r_i: f64,
}

impl Surface {
    pub fn new(n: f64) -> Self {
        Self {
            r_e: ((n - 1.0) / (n + 1.0)).powi(2),
            r_i: diffuse_internal_reflectance(n),
        }
    }

    /// Saunderson's correction of a body reflectance.
    pub fn apply(&self, body: f64) -> f64 {
        self.r_e + (1.0 - self.r_e) * (1.0 - self.r_i) * body / (1.0 - self.r_i * body)
    }
}

/// Unpolarised Fresnel reflectance at incidence cosine `cos_i` from index n1 into n2 (1 past
/// the critical angle).
pub fn fresnel(cos_i: f64, n1: f64, n2: f64) -> f64 {
    let sin_t = n1 / n2 * (1.0 - cos_i * cos_i).max(0.0).sqrt();
    if sin_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin_t * sin_t).sqrt();
    let rs = ((n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t)).powi(2);
    let rp = ((n1 * cos_t - n2 * cos_i) / (n1 * cos_t + n2 * cos_i)).powi(2);
    0.5 * (rs + rp)
}

/// Fresnel reflectance inside a medium of index n against air, averaged over a Lambertian
/// hemisphere: 2∫ r(θ) cos θ sin θ dθ (midpoint rule, 4000 steps; 1e-7 converged).
pub fn diffuse_internal_reflectance(n: f64) -> f64 {
    let steps = 4000;
    let h = std::f64::consts::FRAC_PI_2 / steps as f64;
    (0..steps)
        .map(|i| {
            let t = (i as f64 + 0.5) * h;
            fresnel(t.cos(), n, 1.0) * 2.0 * t.cos() * t.sin() * h
        })
        .sum()
}

/// Kubelka–Munk slab (k = μa, s = μs', thickness d) for diffuse light: (R, T), in a form with
/// no overflow and no 0/0 (E ≤ 1; φ handles q → 0): R → s·d/(1 + s·d), T → 1/(1 + s·d) as
/// k → 0; R → 0, T → e^{−kd} as s → 0.
pub fn km_slab(k: f64, s: f64, d: f64) -> (f64, f64) {
    let k = k.max(0.0);
    let q = (k * (k + 2.0 * s)).sqrt();
    let e = (-q * d).exp();
    let g = 2.0 * d * super::skin::phi(2.0 * q * d);
    let den = (s + k) * g + 1.0 + e * e;
    (s * g / den, 2.0 * e / den)
}

/// The textbook KM slab, R = sinh(bSd)/(a·sinh + b·cosh), T = b/(a·sinh + b·cosh) (overflows
/// for thick slabs; used only to check `km_slab`).
pub fn km_slab_textbook(k: f64, s: f64, d: f64) -> (f64, f64) {
    let a = 1.0 + k / s;
    let b = (a * a - 1.0).sqrt();
    let (sh, ch) = ((b * s * d).sinh(), (b * s * d).cosh());
    (sh / (a * sh + b * ch), b / (a * sh + b * ch))
}

/// Layer `top` over `bottom` (R, T each): the combined (R, T).
pub fn add_layers(top: (f64, f64), bottom: (f64, f64)) -> (f64, f64) {
    let den = 1.0 - top.0 * bottom.0;
    (
        top.0 + top.1 * top.1 * bottom.0 / den,
        top.1 * bottom.1 / den,
    )
}

/// The body reflectance (under the surface) of one band.
pub fn body_reflectance(b: &LayeredBand, fmel: f64, fblood: f64) -> f64 {
    let epi = km_slab(b.epi0 + b.epi_mel * fmel, b.epi_s, D_EPI_CM);
    let pap = km_slab(b.pap_a, b.mu_s, D_PAP_CM);
    let ret = km_slab(b.ret0 + b.ret_blood * fblood, b.mu_s, D_RET_CM);
    add_layers(epi, add_layers(pap, ret)).0
}

/// The measured reflectance of one band.
pub fn reflectance_band(b: &LayeredBand, surface: &Surface, fmel: f64, fblood: f64) -> f64 {
    surface.apply(body_reflectance(b, fmel, fblood))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stable_slab_equals_textbook_and_has_the_limits() {
        for &(k, s, d) in &[
            (1.0, 20.0, 0.01),
            (30.0, 5.0, 0.012),
            (0.3, 50.0, 0.15),
            (500.0, 6.0, 0.012),
        ] {
            let (r, t) = km_slab(k, s, d);
            let (r0, t0) = km_slab_textbook(k, s, d);
            assert!(
                (r - r0).abs() < 1e-12 && (t - t0).abs() < 1e-12,
                "{k} {s} {d}"
            );
        }
        let (r, t) = km_slab(0.0, 40.0, 0.1);
        assert!((r - 4.0 / 5.0).abs() < 1e-12 && (t - 1.0 / 5.0).abs() < 1e-12);
        let (r, t) = km_slab(3.0, 0.0, 0.1);
        assert!(r == 0.0 && (t - (-0.3f64).exp()).abs() < 1e-12);
        // A thick slab: the textbook form overflows, the stable one gives (1-β)/(1+β).
        let (k, s): (f64, f64) = (5.0, 30.0);
        let beta = (k / (k + 2.0 * s)).sqrt();
        assert!((km_slab(k, s, 1e4).0 - (1.0 - beta) / (1.0 + beta)).abs() < 1e-12);
        assert!(km_slab_textbook(k, s, 1e4).0.is_nan());
    }

    #[test]
    fn slabs_stay_finite_and_physical_at_extremes() {
        for k in [0.0, 1e-30, 1e-3, 1.0, 1e4, 1e8, f64::MIN_POSITIVE] {
            for s in [0.0, 1e-30, 1.0, 1e4, 1e8] {
                for d in [0.0, 1e-9, 0.013, 10.0] {
                    let (r, t) = km_slab(k, s, d);
                    assert!(
                        r.is_finite()
                            && t.is_finite()
                            && r >= 0.0
                            && t >= 0.0
                            && r + t <= 1.0 + 1e-12,
                        "k {k} s {s} d {d}: ({r}, {t})"
                    );
                }
            }
        }
        assert_eq!(km_slab(0.0, 0.0, 0.1), (0.0, 1.0));
        let s = Surface::new(N_SKIN);
        for body in [0.0, 1e-300, 0.5, 1.0 - 1e-12] {
            assert!(s.apply(body).is_finite());
        }
    }

    #[test]
    fn one_slab_on_black_is_the_papers_dermis() {
        let (mu_a, mu_s) = (2.5, 35.0);
        let paper = super::super::skin::r_dermis(mu_a, mu_s, 0.3);
        assert!((km_slab(mu_a, mu_s, 0.3).0 - paper).abs() < 1e-12);
    }

    #[test]
    fn layer_addition_splits_a_slab_exactly_and_conserves_energy() {
        // Two halves of a slab, added, are the slab (KM is exact under splitting).
        for &(k, s, d) in &[(2.0, 20.0, 0.01), (8.0, 40.0, 0.2), (300.0, 8.0, 0.013)] {
            let whole = km_slab(k, s, d);
            let half = km_slab(k, s, d / 2.0);
            let sum = add_layers(half, half);
            assert!((whole.0 - sum.0).abs() < 1e-13 && (whole.1 - sum.1).abs() < 1e-13);
        }
        // Non-absorbing slabs: R + T = 1 for each and for the stack.
        let (x, y) = (km_slab(0.0, 10.0, 0.1), km_slab(0.0, 25.0, 0.05));
        let s = add_layers(x, y);
        assert!((s.0 + s.1 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn fresnel_and_saunderson_match_known_values() {
        // n = 1.5: 4 % at normal incidence; the internal diffuse reflectance ≈ 0.596 (Judd).
        assert!((Surface::new(1.5).r_e - 0.04).abs() < 1e-12);
        assert!((diffuse_internal_reflectance(1.5) - 0.596).abs() < 2e-3);
        let s = Surface::new(N_SKIN);
        assert_eq!(s.apply(0.0), s.r_e);
        assert!(
            (s.apply(1.0) - 1.0).abs() < 1e-12,
            "a white body stays white"
        );
        // Monotonic in the body reflectance.
        assert!(s.apply(0.3) < s.apply(0.31));
    }
}
