# Reference vehicle of ride_vibration: a UIC-Z1 passenger coach on Y 32 bogies, running on a
# one-mass-per-wheelset track (Dumitriu, "Influence of the vertical suspension on the vibration
# behavior in the railway vehicles", Fig. 1). The paper prints no parameter table: the values
# below and their provenance are those of docs/model-notes.md.
#
# Every entry: value (SI), unit (checked on load), provenance (free text).
# "per" follows the paper: 2*k_zc is the secondary stiffness of one bogie (so k_zc is per side),
# 2*k_zb is the primary stiffness of one wheelset (so k_zb is per axle box).
name: UIC-Z1 coach on Y 32 bogies (reference)

geometry:
  L:       {value: 26.4, unit: m, provenance: standard UIC-Z1 coach length}
  two_a_c: {value: 19.0, unit: m, provenance: standard bogie-centre distance}
  two_a_b: {value: 2.56, unit: m, provenance: Y 32 bogie wheelbase}
  h_c:     {value: 1.20, unit: m, provenance: "chosen (model-notes): traction link below the carbody neutral fibre"}
  h_b1:    {value: 0.20, unit: m, provenance: "chosen (model-notes): axle guidance below bogie centre of gravity"}
  h_b2:    {value: 0.20, unit: m, provenance: "chosen (model-notes): traction link above bogie centre of gravity"}

carbody:
  m_c:     {value: 34000.0, unit: kg, provenance: assumed}
  EI:      {value: 3.20e9, unit: N*m^2, provenance: fitted to the paper's 8.20 Hz and 22.25 Hz bending modes}
  zeta_m:  {value: 0.02, unit: "1", provenance: "chosen: structural damping ratio of bending mode 2; c_m3 follows stiffness-proportionally (eq 35)"}
  # J_c may be given; if absent it is derived as m_c*L^2/12 (uniform beam).

bogie:
  m_b:     {value: 3200.0, unit: kg, provenance: assumed}
  i_b:     {value: 0.81, unit: m, provenance: "fitted: bogie radius of gyration, J_b = m_b*i_b^2"}

wheelset:
  m_o:     {value: 1500.0, unit: kg, provenance: assumed}

secondary_suspension:
  k_zc:    {value: 0.60e6, unit: N/m, provenance: "fitted (per side)"}
  k_xc:    {value: 1.90e6, unit: N/m, provenance: "fitted (per side)"}
  c_xc:    {value: 30.0e3, unit: N*s/m, provenance: "chosen (per side): Fig. 3 at 200 km/h depends on it"}
  k_thc:   {value: 0.20e6, unit: N*m/rad, provenance: "chosen (per side)"}
  c_thc:   {value: 0.0, unit: N*m*s/rad, provenance: "assumed (per side)"}

primary_suspension:
  k_zb:    {value: 1.10e6, unit: N/m, provenance: "fitted (per axle box)"}
  k_xb:    {value: 10.0e6, unit: N/m, provenance: "assumed (per axle box)"}
  c_xb:    {value: 9.0e3, unit: N*s/m, provenance: "assumed (per axle box)"}

track:
  m_s:     {value: 350.0, unit: kg, provenance: "assumed: track equivalent mass per wheelset"}
  k_zs:    {value: 75.0e6, unit: N/m, provenance: "assumed (per rail)"}
  c_zs:    {value: 50.0e3, unit: N*s/m, provenance: "assumed (per rail)"}
  k_H:     {value: 1.5e9, unit: N/m, provenance: "assumed: linearised Hertz contact (per wheel)"}

# Vertical damping: either the paper's ratios (eq 46) or explicit c-values c_zc (N*s/m, per side)
# and c_zb (N*s/m, per axle box) -- not both for the same level.
damping:
  zeta_c:  {value: 0.12, unit: "1", provenance: "paper, reference secondary damping ratio (eq 46)"}
  zeta_b:  {value: 0.22, unit: "1", provenance: "paper, reference primary damping ratio (eq 46)"}

# Optional: the rear bogie's suspension where it differs from the front's (sections above),
# e.g. a worn damper. Any of k_zc, k_xc, c_xc, k_thc, c_thc, k_zb, k_xb, c_xb and zeta_c|c_zc,
# zeta_b|c_zb, same units; a rear ratio uses the rear's stiffness in eq 46, a damper not
# given is the front's (same c). The model then couples the two systems (model/coupled.py).
# rear_bogie:
#   zeta_c:  {value: 0.06, unit: "1", provenance: "rear secondary dampers worn (workshop test)"}
