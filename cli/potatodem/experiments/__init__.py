"""One module per virtual test: parameters → deck → run → observables."""
