"""Sound propagation: paths, BTM edge diffraction, UTD, rendering."""
