# The ten undamped natural frequencies the paper reports for its vehicle (Dumitriu, Table of
# docs/model-notes.md, "What this parameter set must reproduce"), as a modes file for
# `ride-vibration calibrate --modes`: the reference vehicle's EI, k_zc, k_xc, k_zb and i_b were
# fitted to these. Uncertainties: half a unit of the last printed digit, widened to 0.01 Hz
# (an assumption: the paper states none).
modes:
  - {name: bounce, frequency_hz: 1.17, uncertainty_hz: 0.01}
  - {name: pitch, frequency_hz: 1.46, uncertainty_hz: 0.01}
  - {name: bogie forward, frequency_hz: 3.76, uncertainty_hz: 0.01}
  - {name: bogie forward antisymmetric, frequency_hz: 3.81, uncertainty_hz: 0.01}
  - {name: bogie bounce, frequency_hz: 6.61, uncertainty_hz: 0.01}
  - {name: bogie antisymmetric bounce, frequency_hz: 6.66, uncertainty_hz: 0.01}
  - {name: first bending, frequency_hz: 8.20, uncertainty_hz: 0.01}
  - {name: bogie pitch, frequency_hz: 9.63, uncertainty_hz: 0.01}
  - {name: bogie antisymmetric pitch, frequency_hz: 9.61, uncertainty_hz: 0.01}
  - {name: antisymmetric bending, frequency_hz: 22.25, uncertainty_hz: 0.01}
