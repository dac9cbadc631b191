#!/usr/bin/env python3
"""The `layered` skin preset in NumPy: an independent twin of src/physics/layered.rs.

Optional for users, never run in CI. It reads the project's own tables (data/spectra), works on
a 1 nm grid, and prints the reference values that src/physics/skin.rs tests the Rust model
against (R at 450 / 550 / 650 nm, table nodes, so no interpolation enters), and the spectral
CIELAB (D65, CIE 1931 2 deg, white = a perfect diffuse reflector) of each point. It is also the
model the preset's fitted constants (A_EPI, D_EPI, F_PAP) were searched on, by Nelder-Mead over
per-type CIELAB targets and the pulse signature, before the type ranges were tuned with
`biofacenet bench --only fidelity`.

    pip install numpy
    python3 scripts/layered_reference.py [FMEL FBLOOD ...]
"""
import csv
import os
import sys

import numpy as np

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data", "spectra")
L = np.arange(400, 721, 1.0)

# PHYSICS.md section 2 (shared with the paper preset)
RHO, C_EU, C_PH = 0.61, 80.0, 12.0
C_HB, M_HB, LN10 = 150.0, 66500.0, 2.303
S_PAP, S_ART = 0.75, 0.97
# src/physics/layered.rs
N_SKIN = 1.5
D_EPI, D_PAP, D_RET = 0.013, 0.01, 0.2
F_PAP = 0.01
A_EPI, B_EPI = 10.5, 0.69


def column(name, col):
    with open(os.path.join(DATA, name)) as f:
        rows = list(csv.reader(f))
    head = rows[0]
    x = np.array([float(r[0]) for r in rows[1:]])
    y = np.array([float(r[head.index(col)]) for r in rows[1:]])
    return np.interp(L, x, y)


eu = column("melanin_extinction_bioface_10nm.csv", "eumelanin_ext_cm-1_per_gL")
ph = column("melanin_extinction_bioface_10nm.csv", "pheomelanin_ext_cm-1_per_gL")
hbo2 = column("hemoglobin_extinction_prahl_2nm.csv", "hbo2_cm-1_per_M")
hb = column("hemoglobin_extinction_prahl_2nm.csv", "hb_cm-1_per_M")
cmf = [column("cie1931_2deg_cmf_1nm.csv", c) for c in ("x_bar", "y_bar", "z_bar")]
d65 = column("cie_illuminant_d65_5nm.csv", "value")

mu_mel = RHO * C_EU * eu + (1 - RHO) * C_PH * ph
mu_base = 0.244 + 85.3 * np.exp(-(L - 154) / 66.2)
mu_s_dermis = 2e12 * L ** -4 + 2e5 * L ** -1.5
mu_s_epi = A_EPI * (L / 500) ** -B_EPI


def mu_blood(sat):
    return LN10 * (C_HB / M_HB) * (sat * hbo2 + (1 - sat) * hb)


def phi(y):
    y = np.asarray(y, dtype=float)
    return np.where(y < 1e-8, 1 - 0.5 * y, -np.expm1(-y) / np.maximum(y, 1e-300))


def slab(k, s, d):
    """Kubelka-Munk slab (k = mu_a, s = mu_s'): R, T for diffuse light."""
    q = np.sqrt(k * (k + 2 * s))
    e = np.exp(-q * d)
    g = 2 * d * phi(2 * q * d)
    den = (s + k) * g + 1 + e * e
    return s * g / den, 2 * e / den


def over(top, bottom):
    r1, t1 = top
    r2, t2 = bottom
    den = 1 - r1 * r2
    return r1 + t1 * t1 * r2 / den, t1 * t2 / den


def fresnel(ci, n1, n2):
    st = n1 / n2 * np.sqrt(np.maximum(0, 1 - ci ** 2))
    ct = np.sqrt(np.maximum(0, 1 - st ** 2))
    rs = ((n1 * ci - n2 * ct) / (n1 * ci + n2 * ct)) ** 2
    rp = ((n1 * ct - n2 * ci) / (n1 * ct + n2 * ci)) ** 2
    return np.where(st >= 1, 1.0, 0.5 * (rs + rp))


def internal_diffuse(n, steps=20000):
    t = (np.arange(steps) + 0.5) / steps * np.pi / 2
    return np.sum(fresnel(np.cos(t), n, 1.0) * 2 * np.cos(t) * np.sin(t)) * (np.pi / 2 / steps)


R_E = ((N_SKIN - 1) / (N_SKIN + 1)) ** 2
R_I = internal_diffuse(N_SKIN)


def reflectance(fmel, fblood):
    epi = slab(fmel * mu_mel + (1 - fmel) * mu_base, mu_s_epi, D_EPI)
    pap = slab(F_PAP * mu_blood(S_PAP) + (1 - F_PAP) * mu_base, mu_s_dermis, D_PAP)
    ret = slab(fblood * mu_blood(S_ART) + (1 - fblood) * mu_base, mu_s_dermis, D_RET)
    body = over(epi, over(pap, ret))[0]
    return R_E + (1 - R_E) * (1 - R_I) * body / (1 - R_I * body)


def lab(r):
    xyz = np.array([np.sum(d65 * r * c) for c in cmf])
    white = np.array([np.sum(d65 * c) for c in cmf])
    t = xyz / white
    f = np.where(t > (6 / 29) ** 3, np.cbrt(t), t / (3 * (6 / 29) ** 2) + 4 / 29)
    return 116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])


def main(argv):
    points = [(0.013, 0.02), (0.10, 0.05), (0.4, 0.03)]
    if argv:
        vals = [float(v) for v in argv]
        points = list(zip(vals[0::2], vals[1::2]))
    idx = [int(np.where(L == w)[0][0]) for w in (450, 550, 650)]
    print(f"r_e {R_E:.6f}  r_i {R_I:.6f}")
    for fmel, fblood in points:
        r = reflectance(fmel, fblood)
        l, a, b = lab(r)
        vals = " / ".join(f"{r[i]:.5f}" for i in idx)
        print(f"fmel {fmel} fblood {fblood}: R 450/550/650 = {vals}   L* {l:.2f} a* {a:.2f} b* {b:.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
