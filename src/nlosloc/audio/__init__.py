"""Auditory front end: sound events, arrivals, direction finding, spectra, bounds."""
