"""The project's command line (`./mde`)."""
