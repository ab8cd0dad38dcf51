"""Observation likelihoods over a grid of the map (log domain).

* :mod:`visual` — the camera: detection and no-detection (eq. 4);
* :mod:`paper` — the published diffraction (eqs. 5–6) and reflection (eqs. 7–8)
  likelihoods, and the direct-sound one for LOS events;
* :mod:`physics` — beyond the paper: per cell, the predicted diffraction and
  reflection paths scored on the measured time difference, reflection
  direction and diffraction loss;
* :mod:`calibration` — the map from diffraction loss to NLOS angle, θ̂_d = f(L_d).

Every likelihood is a ``(ny, nx)`` array of log-likelihoods on the grid's cell
centres; joint likelihoods (eqs. 3 and 9) are their sums.
"""
