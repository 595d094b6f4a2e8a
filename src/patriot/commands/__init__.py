"""One module per ``patriot`` verb; each keeps to argument parsing and calls into the library."""
